"""The ground floor: what every layer may import and which imports no other extlearn module.

- ``errors``: ExtlearnError, the one-line error every command prints;
- ``config``: settings as dataclass fields (``option``), their checks and CLI options;
- ``fileio``: bounded reads, atomic writes, output checks and the one-writer lock;
- ``safe_pickle``: the restricted unpickler for LEARN's files.
"""
