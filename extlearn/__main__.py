import sys

from extlearn.cli import main

sys.exit(main())
