"""Plots (the paper's Fig. 3 over all tasks, Fig. 4-5 per task) and one self-contained HTML
report with the tables, written into the grid folder from its stored results."""

from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path

from extlearn.common.errors import ExtlearnError, first_line
from extlearn.common.fileio import atomic_write_text
from extlearn.experiments.forks import FORKS_ABOVE_0, STEERING_TARGET
from extlearn.experiments.stats import band, curves, load_runs, summarize
from extlearn.kinds import KINDS
from extlearn.rl.records import args_from_dict, read_config
from extlearn.shaping.trace import plot, solution_trace

LABELS = {name: k.label for name, k in KINDS.items()}
COLORS = {name: k.color for name, k in KINDS.items()}


def finite(obj):
    """The summary with every NaN or infinity as null: valid JSON for any reader."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    return obj


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_overall(grid_dir: Path, out: Path) -> Path:
    plt = _plt()
    grid, data = curves(grid_dir)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for kind, per_task in data.items():
        mean, lo, hi = band(per_task)
        ax.plot(grid, mean, color=COLORS.get(kind), label=LABELS.get(kind, kind))
        ax.fill_between(grid, lo, hi, color=COLORS.get(kind), alpha=0.2)
    ax.set_xlabel("timesteps")
    ax.set_ylabel("successful episodes (mean over tasks)")
    ax.set_title(f"All tasks ({len(next(iter(data.values())))}), 95% t bands", fontsize=10)
    ax.legend(fontsize=8)
    fig.savefig(out, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return out


def plot_per_task(grid_dir: Path, out: Path) -> Path:
    plt = _plt()
    grid, data = curves(grid_dir)
    tasks = sorted({t for d in data.values() for t in d})
    cols = min(4, len(tasks))
    rows = (len(tasks) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 2.8 * rows), squeeze=False)
    for ax, t in zip(axes.flat, tasks, strict=False):
        for kind, per_task in data.items():
            if t in per_task:
                mean, lo, hi = band({t: per_task[t]})
                ax.plot(grid, mean, color=COLORS.get(kind), label=LABELS.get(kind, kind))
                ax.fill_between(grid, lo, hi, color=COLORS.get(kind), alpha=0.2)
        ax.set_title(f"task {t}", fontsize=9)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(tasks):]:
        ax.set_axis_off()
    axes.flat[0].legend(fontsize=7)
    fig.supxlabel("timesteps", fontsize=9)
    fig.supylabel("successful episodes", fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return out


def plot_phi_traces(spec: dict, runs: list[dict], out: Path) -> tuple[Path | None, list[str]]:
    """phi and the language reward along the stored solution of the grid's first task: one panel
    per shaped reward kind, built as that kind's first run there built it (its reward model,
    instruction, form and lambda). A kind whose run cannot be rebuilt here (a reward model or
    LEARN's data not at the stored path, or a model that is not the run's) is left out, with why."""
    from extlearn.rl.train import Prepared  # torch and SB3: only for this figure

    task = spec["tasks"][0]
    traces, left_out = [], []
    for kind in spec["rewards"]:
        mine = sorted((r for r in runs if r["reward"] == kind and r["task"] == task),
                      key=lambda r: (r.get("instruction") or 0, r["seed"]))
        if not mine or not KINDS[kind].shapes:
            continue
        try:
            stored = read_config(mine[0]["folder"])
            args = args_from_dict(stored["args"])
            prepared = Prepared(args, n_envs=1)
            if args.identity() != stored["identity"]:
                raise ExtlearnError(f"{args.align_model}: not the reward model this run trained with")
        except (ExtlearnError, OSError, KeyError, ValueError) as e:
            left_out.append(f"{LABELS.get(kind, kind)}: {first_line(e)}")
            continue
        traces.append(solution_trace(task, prepared.ckpt_dir, prepared.potential, shaping=prepared.shaping,
                                     title=f"{LABELS.get(kind, kind)} ({args.shaping}, lambda {args.lam:g})"))
    if not traces:
        out.unlink(missing_ok=True)  # a figure of an earlier report
        return None, left_out
    return plot(traces, out, strip=0), left_out


def plot_fork_shares(forks: dict, out: Path) -> Path:
    """Instructed share by arm, one panel per fork: each arm's mean over its runs, training (light)
    and final policy (dark), with 95% t intervals; ExtOnly's is its share of goal A (the base rate)."""
    plt = _plt()
    per_fork = forks["per_fork"]
    fig, axes = plt.subplots(1, len(per_fork), figsize=(3.8 * len(per_fork), 3.4), squeeze=False, sharey=True)
    for ax, (fork, f) in zip(axes.flat, per_fork.items(), strict=True):
        for i, arm in enumerate(f["arms"].values()):
            for dx, phase, alpha in ((-0.18, "training", 0.45), (0.18, "final", 1.0)):
                v = arm[phase]["instructed_share"]
                if v["mean"] is None:
                    continue
                err = None if v["ci"] is None else [[v["mean"] - v["ci"][0]], [v["ci"][1] - v["mean"]]]
                ax.bar(i + dx, v["mean"], 0.36, yerr=err, color=COLORS.get(arm["reward"]), alpha=alpha, capsize=2)
        ax.set_xticks(range(len(f["arms"])), [n.replace(" told ", "\ntold ") for n in f["arms"]], fontsize=7,
                      rotation=45, ha="right")
        ax.axhline(0.5, color="0.6", lw=0.8, ls=":")
        ax.set_ylim(0, 1.05)
        ax.set_title(f"fork {f['label']} ({fork})", fontsize=9)
    axes.flat[0].set_ylabel("instructed share (light: training; dark: final policy)", fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return out


def _share(v: dict) -> str:
    return _fmt(v, 2) + (f" ({v['runs']} runs" + (f", {v['without_success']} without a success)"
                                                 if v.get("without_success") else ")") if "runs" in v else "")


def _steer(v: dict) -> str:
    left = f", {v['seeds_left_out']} seeds left out" if v.get("seeds_left_out") else ""
    return _fmt(v, 2) + f" ({v['seeds']} seeds{left})"


def _forks_section(forks: dict | None, fig: Path | None, img) -> str:
    """A fork grid's measures: steering pooled and per fork, and each fork's arms."""
    if not forks:
        return ""
    pooled = [[LABELS.get(k, k), _fmt(v["training"], 2), _fmt(v["final"], 2),
               f"{v['final']['forks_above_0']} of {v['final']['forks']}",
               "met" if forks["rule"][k]["met"] else "not met"] for k, v in forks["pooled"]["steering"].items()]
    parts = ["<h2>Forks: does the agent go where it is told?</h2>",
             "<p>Steering = the share of goal A among a run's successes when told A, minus that share when told B, "
             "per seed; [95% t interval over seeds], pooled: the mean of the forks' means [Welch-Satterthwaite]. "
             f"Rule: pooled final-policy steering at least {STEERING_TARGET} with its interval above 0, and above 0 "
             f"on at least {FORKS_ABOVE_0} forks. Instructed share = successes at the run's own task's goal over "
             "all its successes (ExtOnly: goal A, the base rate).</p>",
             _table(pooled, ["reward", "steering, training", "steering, final policy", "forks above 0", "rule"])]
    if fig is not None:
        parts.append(img(fig))
    for fork, f in forks["per_fork"].items():
        a, b = f["goals"]
        rows = [[name, arm["runs"]] + [x for phase in ("training", "final") for x in (
                    "-" if arm[phase]["successes"] is None else
                    f"{arm[phase]['successes'][str(a)]} / {arm[phase]['successes'][str(b)]}",
                    _share(arm[phase]["instructed_share"]))]
                for name, arm in f["arms"].items()]
        steer = [[LABELS.get(k, k), _steer(v["training"]), _steer(v["final"])] for k, v in f["steering"].items()]
        parts += [f"<h3>Fork {f['label']} ({html.escape(fork)}): goal A = task {a}, goal B = task {b}</h3>",
                  _table(rows, ["arm", "runs", f"training successes at {a} / {b}", "training instructed share",
                                f"final successes at {a} / {b}", "final instructed share"]),
                  _table(steer, ["reward", "steering, training", "steering, final policy"]) if steer else ""]
    return "".join(parts)


def _recipe(spec: dict) -> str:
    recipe = spec.get("recipe")
    return "" if not recipe else (f" Recipe <code>{html.escape(str(recipe))}</code> (extlearn recipes): shaping form "
                                  f"<code>{spec.get('shaping')}</code>, &lambda; {spec.get('lam')}, phi_smooth "
                                  f"{spec.get('phi_smooth')}.")


def _whose(spec: dict) -> str:
    tasks = spec.get("instruction_tasks")
    if not tasks:
        return ""
    pairs = ", ".join(f"task {t} reads task {o}'s" for t, o in sorted((int(t), o) for t, o in tasks.items()))
    return f" <b>a wrong-instruction control</b>: the language runs of {pairs} instruction;"


def _fmt(v: dict, digits: int) -> str:
    if v.get("mean") is None:
        return "-"
    if v["ci"] is None:  # one run per task: no interval to speak of (said once, under the table)
        return f"{v['mean']:.{digits}f} *"
    return f"{v['mean']:.{digits}f} [{v['ci'][0]:.{digits}f}, {v['ci'][1]:.{digits}f}]"


def _robust(r: dict | None) -> str:
    """rliable's two aggregates of a paired comparison, for the headline."""
    def part(name: str, label: str) -> str | None:
        v = (r or {}).get(name) or {}
        if v.get("value") is None:
            return None
        ci = v.get("ci")
        return f"{label} {v['value']:.2f}" + (f" [{ci[0]:.2f}, {ci[1]:.2f}]" if ci else "")

    bits = [part("iqm_normalized", "IQM of ExtOnly-normalised AUC"), part("iqm_normalized_base", "ExtOnly's own"),
            part("prob_improvement", "P(improvement over ExtOnly)")]
    return "; ".join(b for b in bits if b)


def _headline(s: dict) -> str:
    """The paired ratios against ExtOnly, first: what the grid says."""
    lines = []
    for name, p in s["paired"].items():
        kind, _, base = name.partition("_vs_")
        if base != "none":
            continue
        extra = _robust(p.get("auc_robust"))
        lines.append(f"<li><b>{html.escape(LABELS.get(kind, kind))}</b>: success AUC {html.escape(_ratio(p, 'auc'))} "
                     f"ExtOnly's, final successes {html.escape(_ratio(p, 'final_successes'))} "
                     f"({p['pairs']} task-and-seed pairs){'; ' + html.escape(extra) if extra else ''}</li>")
    return f"<ul>{''.join(lines)}</ul>" if lines else "<p>No kind has ExtOnly partners in this grid.</p>"


def _ratio(p: dict, metric: str) -> str:
    r = p.get("auc_ratio" if metric == "auc" else f"{metric}_ratio")
    key = "ci" if metric == "auc" else f"{metric}_ci"
    if r is None:
        return "-"
    if p.get(f"{key}_unbounded"):
        return f"{r:.2f}x [unbounded: the baseline's mean is within noise of 0]"
    ci = p.get(key)
    return f"{r:.2f}x" + ("" if ci is None else f" [{ci[0]:.2f}, {ci[1]:.2f}]")


def _sign(p: dict) -> str:
    n = p.get("auc_pairs_ahead")
    return "-" if n is None else f"{n['ahead']} / {n['level']} / {n['behind']}"


def _table(rows: list[list[str]], head: list[str]) -> str:
    h = "".join(f"<th>{html.escape(c)}</th>" for c in head)
    b = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><tr>{h}</tr>{b}</table>"


def _phi_section(spec: dict, fig: Path | None, left_out: list[str], img) -> str:
    if fig is None and not left_out:
        return ""
    why = "".join(f"<li>{html.escape(w)}</li>" for w in left_out)
    return (f"<h2>phi along task {spec['tasks'][0]}'s stored solution</h2>"
            + (img(fig) if fig else "") + (f"<p>Not drawn:</p><ul>{why}</ul>" if why else ""))


def write_report(grid_dir: str | Path) -> Path:
    grid_dir = Path(grid_dir)
    spec, runs = load_runs(grid_dir)
    s = summarize(grid_dir)
    fig3 = plot_overall(grid_dir, grid_dir / "fig_overall.png")
    fig4 = plot_per_task(grid_dir, grid_dir / "fig_per_task.png")
    fig_phi, phi_left_out = plot_phi_traces(spec, runs, grid_dir / "fig_phi_traces.png")
    fig_forks = plot_fork_shares(s["forks"], grid_dir / "fig_fork_shares.png") if s.get("forks") else None
    (grid_dir / "summary.json").write_text(json.dumps(finite(s), indent=2, allow_nan=False))
    kinds = list(s["overall"])
    overall = [[LABELS.get(k, k), s["runs"][k], _fmt(s["overall"][k]["auc"], 2),
                _fmt(s["overall"][k]["final_successes"], 1)]
               + (["", "", "", ""] if f"{k}_vs_none" not in s["paired"] else
                  [s["paired"][f"{k}_vs_none"]["pairs"], _sign(s["paired"][f"{k}_vs_none"]),
                   _ratio(s["paired"][f"{k}_vs_none"], "auc"), _ratio(s["paired"][f"{k}_vs_none"], "final_successes")])
               for k in kinds]
    per_task = [[t] + [(_fmt(d[k]["auc"], 2) + "; " + _fmt(d[k]["final_successes"], 1)) if k in d else "-"
                       for k in kinds]
                for t, d in s["per_task"].items()]
    pairs = [[LABELS.get(a, a), LABELS.get(b, b), p["pairs"], _ratio(p, "auc"), _ratio(p, "final_successes")]
             for a, _, b in (name.partition("_vs_") for name in s["paired"]) for p in [s["paired"][f"{a}_vs_{b}"]]
             if b != "none"]
    first = [[t] + [f"{f[k]['per_task'][t]['succeeded']} of {f[k]['per_task'][t]['runs']}"
                    + (f" (first at {f[k]['per_task'][t]['first_steps'][0]:,})"
                       if f[k]["per_task"][t]["first_steps"] else "") for k in kinds]
             for f in [s["first_success"]] for t in s["per_task"]]
    vs_none = [[LABELS.get(k, k), v["runs"], v["both"], v["this_only"], v["none_only"], v["neither"],
                v["on_tasks_none_never"]]
               for k in kinds for v in [s["first_success"][k].get("vs_none")] if v is not None]
    def words(r: dict) -> str:  # which instruction, and whose (the wrong-instruction control)
        if not KINDS[r["reward"]].language:
            return "-"
        return f"{r['instruction']}" + (f" of task {r['instruction_task']}" if r.get("instruction_task") else "")

    per_run = [[f"{r['task']} (fork {r['fork']})" if r.get("fork") else r["task"], r["reward"], words(r), r["seed"],
                r["steps_done"], f"{r['auc']:.3f}", r["final_successes"]]
               for r in sorted(runs, key=lambda r: (r["task"], r["reward"], r["seed"]))]

    def img(p: Path) -> str:
        return f'<img src="data:image/png;base64,{base64.b64encode(p.read_bytes()).decode()}" alt="{p.name}">'

    missing = s["expected_runs"] - sum(s["runs"].values())
    single = any(v["ci"] is None for k in kinds for v in (s["overall"][k]["auc"], s["overall"][k]["final_successes"])
                 if v.get("mean") is not None) or any(
        d[k]["auc"].get("mean") is not None and d[k]["auc"]["ci"] is None for d in s["per_task"].values() for k in d)
    note = "<p>* no interval: one run per task.</p>" if single else ""
    rewards, steps, eval_steps = ", ".join(spec["rewards"]), spec["steps"], spec["eval_steps"]
    body = f"""<h1>extlearn grid: {html.escape(str(spec.get('name')))}</h1>
{_forks_section(s.get("forks"), fig_forks, img)}
<h2>Against ExtOnly (paired: same task and seed)</h2>{_headline(s)}
<p>{len(spec['tasks'])} tasks x {rewards} x instructions {spec['instructions']} x seeds {spec['seeds']};{_whose(spec)}
{steps:,} steps per run, PPO preset <code>{spec['preset']}</code>, final policy evaluated for {eval_steps:,} steps.
{_recipe(spec)}
{sum(s['runs'].values())} of {s['expected_runs']} runs finished{f' (<b>{missing} missing</b>)' if missing else ''}.</p>
<p>AUC: area under cumulative successful episodes vs. timesteps, divided by the step budget (LEARN's).
Final successes: successful episodes of the final policy in the evaluation steps.
Means over tasks of per-task means; [95% t interval, Welch-Satterthwaite]. Paired: the kind's mean over
ExtOnly's on the same tasks and seeds, [95% interval]. IQM and P(improvement): [95% percentile interval of a
bootstrap that resamples runs within each task, ExtOnly's per-task normalising means held fixed: the IQM's
interval leaves out their uncertainty].</p>
<h2>Over all tasks</h2>{_table(overall, ['reward', 'runs', 'AUC', 'final successes', 'pairs with ExtOnly',
                                         'AUC ahead / level / behind', 'AUC / ExtOnly',
                                         'final successes / ExtOnly'])}{note}
{img(fig3)}
{_table(pairs, ['reward', 'against', 'pairs', 'AUC ratio', 'final successes ratio']) if pairs else ''}
<h2>Per task (AUC; final successes)</h2>{_table(per_task, ['task'] + [LABELS.get(k, k) for k in kinds])}{note}
{img(fig4)}
<h2>Runs that ever succeed in training (earliest first success, agent step)</h2>
{_table(first, ['task'] + [LABELS.get(k, k) for k in kinds])}
{('<p>Each run paired with the ExtOnly run of the same task and seed: which of the two ever succeeds in '
  'training; the last column counts its runs that succeed on a task where no ExtOnly run ever does.</p>'
  + _table(vs_none, ['reward', 'runs with an ExtOnly partner', 'both succeed', 'it alone', 'ExtOnly alone',
                     'neither', 'its runs that succeed where ExtOnly never does'])) if vs_none else ''}
{_phi_section(spec, fig_phi, phi_left_out, img)}
<h2>Runs</h2>{_table(per_run, ['task', 'reward', 'instruction', 'seed', 'steps', 'AUC', 'final successes'])}"""
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>extlearn report</title><style>
body{{font-family:sans-serif;max-width:1000px;margin:2em auto}} table{{border-collapse:collapse;margin:1em 0}}
td,th{{border:1px solid #ccc;padding:3px 8px;font-size:13px}} img{{max-width:100%}}</style></head>
<body>{body}</body></html>"""
    out = grid_dir / "report.html"
    atomic_write_text(out, page)
    return out
