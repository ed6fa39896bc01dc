"""The whole pipeline, measured and projected in one run: a profile end to end, the paper profile
projected from per-condition samples of both backends, the stages on N runs, and the FLOP floor.

    python benchmarks/bench_pipeline.py [--profile quick] [--quick-backend batched] [--skip-quick]
        [--sb3-steps 2000] [--batched-steps 1000] [--roof-reps 30] [--eval-reaches 10] [--skip-paper]
        [--stage-seeds 4]
    python benchmarks/bench_pipeline.py --profile smoke --sb3-steps 300 --batched-steps 200 \\
        --roof-reps 3 --eval-reaches 2 --stage-seeds 2          # a fast check that every part runs

All parts run one after the other in this invocation, so every figure sees the same machine.

Printed:

* the machine (CPU model, cores, load average at start and end), torch version, git commit;
* end to end (``--profile``, default quick; ``--quick-backend``, default batched): the commands of
  ``dvc.yaml`` (train, evaluate, shrink-target, coactivation, report), rendered from the
  ``params.yaml`` of the repository with ``profile`` and ``backend`` replaced, run in a temporary
  directory that holds only that params.yaml (the stages read it and write ``outputs/`` there);
  the wall seconds of each stage and the total;
* the stages on N runs (``bench_stages.py``'s pieces: smoke runs trained in a temp dir, then
  ``evaluate_runs`` / ``shrink_runs`` batched and per run, tables checked equal): seconds per run;
* the paper profile projected from the per-condition rates of ``bench_backends.py``'s children (SB3
  one run, batched K = 32, each in its own 1-thread process): per condition the batched job's
  seconds, the training makespan on 2 cores (LPT), the stages for 256 runs, the SB3 path, the FLOP
  floor (matmul FLOP of the study at the measured matmul roof on 2 cores) and each target, with
  met / NOT met computed from the figures.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import re
import shlex
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

BENCH = Path(__file__).resolve().parent
REPO = BENCH.parent
sys.path.insert(0, str(BENCH))

import bench_backends as bb
import bench_stages as bs

from armrepro.batched.nets import ACT_DIM, OBS_DIM  # the actor's input (observation + goal, flattened) and output
from armrepro.runs.schedule import mlp_flops

STAGES = ("train", "evaluate", "shrink-target", "coactivation", "behaviour", "robustness", "extra-training",
          "sensitivity", "report")
K_BATCHED = 32
GRID_PER_SEED = 8  # 2 algos x 2 HER x 2 strengths
# the targets: (figure, comparison, threshold)
TARGET_FLOOR, STRETCH_FLOOR = 1.3, 1.15
TARGET_SB3_RATIO = 12.0
TARGET_STAGE_SHARE = 0.02
TARGET_ROOF = {"td3": 0.85, "ddpg": 0.75}


# --- pure pieces (tests/test_bench_pipeline.py) ------------------------------------------------

def lpt_loads(jobs: list[float], cores: int) -> list[float]:
    """Per-core loads of ``jobs`` scheduled longest first, each to the least-loaded core (LPT greedy)."""
    loads = [0.0] * cores
    for j in sorted(jobs, reverse=True):
        i = min(range(cores), key=lambda c: loads[c])
        loads[i] += j
    return loads


def idle_at_end(loads: list[float]) -> float:
    """Core-seconds the cores sit idle waiting for the last one (makespan - load, summed)."""
    return sum(max(loads) - x for x in loads)


def updates_per_seed(total_timesteps: int, train_freq: int, gradient_steps: int, learning_starts: int) -> int:
    """Gradient updates of one seed: a training phase after every rollout that ends past ``learning_starts``."""
    return (total_timesteps // train_freq - learning_starts // train_freq) * gradient_steps


def condition_flops(update_flops_k: float, k: int, seeds: int, updates: int, acting_steps: int,
                    eval_steps: int, actor_flops: float) -> float:
    """Matmul FLOP of one condition: ``seeds`` x (updates + actor forwards while acting and evaluating).

    ``update_flops_k`` is one batched update of ``k`` seeds; ``acting_steps`` the env steps per seed
    in which the actor acts (after the warm-up), ``eval_steps`` the evaluation steps per seed.
    """
    return seeds * (update_flops_k / k * updates + (acting_steps + eval_steps) * actor_flops)


def floor_seconds(flops: dict[str, float], roof: dict[str, float], cores: int) -> float:
    """Seconds of ``flops[name]`` FLOP at ``roof[name]`` FLOP/s per core, on ``cores`` cores."""
    return sum(f / roof[name] for name, f in flops.items()) / cores


def render_cmd(template: str, params: dict[str, Any]) -> str:
    """A ``dvc.yaml`` command with its ``${...}`` filled as DVC does (dicts -> ``--key value``)."""
    def value(path: str) -> Any:
        v: Any = params
        for part in path.split("."):
            v = v[part]
        return v

    def scalar(v: Any) -> str:
        return ("true" if v else "false") if isinstance(v, bool) else str(v)

    def sub(m: re.Match[str]) -> str:
        v = value(m.group(1).strip())
        if not isinstance(v, dict):
            return scalar(v)
        out: list[str] = []
        for key, x in v.items():
            if isinstance(x, bool):
                out += [f"--{key}"] if x else []
            elif isinstance(x, list):
                out += [f"--{key}", *(scalar(y) for y in x)]
            else:
                out += [f"--{key}", scalar(x)]
        return " ".join(out)

    return re.sub(r"\$\{([^}]+)\}", sub, template)


def verdict(ok: bool) -> str:
    """'met' or 'NOT met'."""
    return "met" if ok else "NOT met"


# --- the machine ---------------------------------------------------------------------------------

def load_avg() -> str:
    """The 1/5/15-minute load average."""
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def git_commit() -> str:
    """Short HEAD commit of the repository, with ' dirty' when the work tree has changes."""
    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(REPO), *args], capture_output=True, text=True, check=True).stdout

    return git("rev-parse", "--short", "HEAD").strip() + (" dirty" if git("status", "--porcelain").strip() else "")


# --- part 1: a profile end to end ----------------------------------------------------------------

def stage_commands(profile: str, backend: str) -> tuple[dict[str, Any], dict[str, list[str]]]:
    """(params.yaml with ``profile`` and ``backend`` set, each stage's command from dvc.yaml)."""
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params.update(profile=profile, backend=backend)
    stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
    cmds = {}
    for name in STAGES:
        argv = shlex.split(render_cmd(stages[name]["cmd"], params))
        if argv[0] != "python":
            raise SystemExit(f"dvc.yaml stage {name}: expected a 'python ...' command, got {argv[0]!r}")
        cmds[name] = [sys.executable, *argv[1:]]
    return params, cmds


def run_end_to_end(profile: str, backend: str) -> tuple[dict[str, float], int]:
    """(wall seconds of each stage, runs evaluated) of the whole pipeline in a temp directory."""
    import pandas as pd

    params, cmds = stage_commands(profile, backend)
    env = dict(os.environ, MPLBACKEND="Agg", PATH=str(Path(sys.executable).parent) + os.pathsep
               + os.environ.get("PATH", ""))
    secs: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="bench_pipeline_") as tmpd:
        tmp = Path(tmpd)
        (tmp / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
        for name, argv in cmds.items():
            t0 = time.perf_counter()
            res = subprocess.run(argv, check=False, cwd=tmp, env=env, capture_output=True, text=True)
            secs[name] = time.perf_counter() - t0
            if res.returncode != 0:
                raise SystemExit(f"stage {name} failed ({shlex.join(argv)}):\n{res.stdout[-3000:]}\n"
                                 f"{res.stderr[-3000:]}")
            print(f"  {name:<15}{secs[name]:>9.1f} s   {shlex.join(argv[1:])}", flush=True)
        n_runs = len(pd.read_csv(tmp / "outputs" / profile / backend / "eval" / "runs.csv"))
    return secs, n_runs


# --- part 3: the stages on N runs ----------------------------------------------------------------

@dataclass
class StageTimes:
    """Seconds of evaluate and shrink-target over ``n_runs`` runs, batched and per run."""

    n_runs: int
    group: int  # seeds per condition (batched group size)
    batched: dict[str, float]
    per_run: dict[str, float]

    def per_run_s(self, mode: str) -> float:
        """Seconds per run of evaluate + shrink-target, ``mode`` 'batched' or 'per-run'."""
        d = self.batched if mode == "batched" else self.per_run
        return sum(d.values()) / self.n_runs


def stage_settings() -> tuple[int, int, tuple[float, ...], float]:
    """(evaluate reaches, shrink-target reaches, its radii, evaluate radius) of params.yaml."""
    p = yaml.safe_load((REPO / "params.yaml").read_text())
    return (int(p["evaluate"]["n-reaches"]), int(p["shrink_target"]["n-reaches"]),
            tuple(float(r) for r in p["shrink_target"]["radii"]), float(p["evaluate"]["radius"]))


def measure_stages(seeds: int) -> StageTimes:
    """evaluate / shrink-target of smoke runs (HER, strength 1, td3 + ddpg), batched and per run, 1 job."""
    import pandas as pd

    from armrepro.publish import tables
    from armrepro.stages.common import select_runs
    from armrepro.stages.evaluate import evaluate_runs
    from armrepro.stages.shrink_target import shrink_runs

    n_ev, n_sh, radii, radius = stage_settings()
    algos = ["td3", "ddpg"]
    with tempfile.TemporaryDirectory(prefix="bench_pipeline_stages_") as tmpd:
        tmp = Path(tmpd)
        with contextlib.redirect_stderr(io.StringIO()):  # the driver's per-evaluation progress lines
            t_train, _ = bs.timed(bs.train_runs, tmp / "outputs" / "runs" / "smoke", algos, seeds)
        print(f"  trained {len(algos) * seeds} smoke runs (sb3, HER, strength 1.0) in {t_train:.0f} s (not timed)")
        grid = ["her=true", "strength=1.0", f"algo={','.join(algos)}", f"seed=range(0,{seeds})"]
        bs.write_study_plan(tmp / "outputs", "smoke", "sb3", grid)
        runs = select_runs("smoke", tmp / "outputs", False, "bench", "sb3", grid, keep_stale=True).runs
        res: dict[str, dict[str, float]] = {}
        tabs: dict[str, list[pd.DataFrame]] = {}
        for mode in ("per-run", "batched"):
            per_run = mode == "per-run"
            t_ev, (ev, _) = bs.timed(evaluate_runs, "evaluate", runs, tmp / mode, tables.EVAL_DIR, tables.EVAL_LOGS,
                                     n_ev, radius, 1, False, per_run)
            t_sh, (sh, _) = bs.timed(shrink_runs, runs, n_sh, radii, 1, False, per_run)
            res[mode] = {"evaluate": t_ev, "shrink-target": t_sh}
            tabs[mode] = [pd.DataFrame([x for r in ev for x in r["reaches"]]),
                          pd.DataFrame([x for r in sh for x in r["reaches"]])]
        for b, r in zip(tabs["batched"], tabs["per-run"]):
            pd.testing.assert_frame_equal(b, r, check_exact=True)
    return StageTimes(len(runs), seeds, res["batched"], res["per-run"])


def same_eval_cost_as_paper() -> bool:
    """True when the smoke and paper configs differ only in the training budget (same nets, env, arm)."""
    import dataclasses

    from armrepro.config import compose_config

    a, b = compose_config(["profile=smoke"]), compose_config(["profile=paper"])
    differ = {f.name for f in dataclasses.fields(a) if getattr(a, f.name) != getattr(b, f.name)}
    return differ <= {"profile", "out_root"} and not a.env.terminate_on_success


# --- part 2: the paper profile projected ---------------------------------------------------------

def measure_conditions(sb3_steps: int, batched_steps: int, eval_reaches: int) -> dict[tuple[str, str], dict]:
    """Per condition: the SB3 child and the batched K=32 child of bench_backends (one 1-thread process each)."""
    res = {}
    for algo, her in bb.CONDITIONS:
        sb3 = bb._child(["sb3", algo, her, sb3_steps, eval_reaches])
        bat = bb._child(["batched", algo, her, K_BATCHED, batched_steps, eval_reaches])
        res[(algo, her)] = {"sb3": sb3, "batched": bat}
        print(f"  {label(algo, her):<10} SB3 {sb3['train']:>7.0f} train {sb3['eval']:>7.0f} eval steps/s | "
              f"batched K={K_BATCHED} {bat['train']:>7.0f} train {bat['eval']:>7.0f} eval seed-steps/s",
              flush=True)
    return res


def label(algo: str, her: str) -> str:
    """DDPG, DDPG-HER, TD3, TD3-HER."""
    return algo.upper() + ("-HER" if her == "true" else "")


def job_seconds(rates: dict[str, float], seeds: int) -> float:
    """Seconds of ``seeds`` seeds x (paper training steps + 8 evaluations of 100 reaches) at ``rates``."""
    eval_steps = bb.PAPER_EVALS * bb.PAPER_EVAL_REACHES * bb.REACH_STEPS
    return seeds * (bb.PAPER_STEPS / rates["train"] + eval_steps / rates["eval"])


def study_flops(roofs: dict[str, dict[str, float]], stage_reaches: int) -> tuple[dict[str, float], dict[str, int]]:
    """(matmul FLOP of the paper study per algo, updates per seed per algo), from the composed paper configs."""
    from armrepro.config import compose_config

    flops: dict[str, float] = {}
    updates: dict[str, int] = {}
    eval_steps = bb.PAPER_EVALS * bb.PAPER_EVAL_REACHES * bb.REACH_STEPS + stage_reaches * bb.REACH_STEPS
    for algo in ("td3", "ddpg"):
        total = 0.0
        for her in ("false", "true"):
            c = compose_config(["profile=paper", f"algo={algo}", f"her={her}"])
            a, p = c.algo, c.profile
            n_up = updates_per_seed(p.total_timesteps, a.train_freq, a.gradient_steps, a.learning_starts)
            actor = mlp_flops([OBS_DIM, *a.net_arch, ACT_DIM])
            total += bb.PAPER_STRENGTHS * condition_flops(
                roofs[algo]["flops"], K_BATCHED, p.n_seeds, n_up, p.total_timesteps - a.learning_starts,
                eval_steps, actor)
            updates[algo] = n_up
        flops[algo] = total
    return flops, updates


def project(res: dict[tuple[str, str], dict], roofs: dict[str, dict[str, float]], stages: StageTimes | None,
            e2e: tuple[dict[str, float], int] | None) -> None:
    """Print the paper profile's projection and the targets."""
    cores, n_study = bb.CORES, len(bb.CONDITIONS) * bb.PAPER_STRENGTHS * bb.PAPER_SEEDS
    print(f"\npaper profile projected: {len(bb.CONDITIONS)} conditions x {bb.PAPER_STRENGTHS} strengths x "
          f"{bb.PAPER_SEEDS} seeds x {bb.PAPER_STEPS} steps + {bb.PAPER_EVALS} evaluations of "
          f"{bb.PAPER_EVAL_REACHES} reaches of {bb.REACH_STEPS} steps, {cores} cores")
    print("  (each condition's measured rate is used for both strengths: strength changes the arm's "
          "force, not the nets or the step count)")
    jobs_b = {(c, s): job_seconds(r["batched"], bb.PAPER_SEEDS) for c, r in res.items()
              for s in range(bb.PAPER_STRENGTHS)}
    for (algo, her), r in res.items():
        print(f"  batched job {label(algo, her):<9} (32 seeds, one strength): {jobs_b[((algo, her), 0)]:>7.0f} s")
    loads = lpt_loads(list(jobs_b.values()), cores)
    train_b = max(loads)
    print(f"  training makespan, {len(jobs_b)} jobs longest first on {cores} cores: {train_b:.0f} s "
          f"(core loads {', '.join(f'{x:.0f}' for x in loads)} s; idle at the end {idle_at_end(loads):.0f} core-s)")

    n_ev, n_sh, radii, _ = stage_settings()
    extra = 0.0
    if stages is not None:
        stage_b = stages.per_run_s("batched") * n_study / cores
        stage_p = stages.per_run_s("per-run") * n_study / cores
        note = (f"evaluate + shrink-target {stages.per_run_s('batched'):.3f} s per run x {n_study} runs, "
                f"measured with 1 job, divided by {cores} workers")
        if e2e is not None:
            secs, n_e2e = e2e
            extra = (secs["coactivation"] + secs["behaviour"] + secs["robustness"]) / n_e2e * n_study + secs["report"]
            note += (f" + coactivation, behaviour and robustness scaled per run from the end-to-end part + report once "
                     f"({extra:.0f} s, one process)")
        else:
            note += " (coactivation, behaviour, robustness and report left out: --skip-quick)"
        stage_b, stage_p = stage_b + extra, stage_p + extra
        print(f"  stages, batched path: {stage_b:.0f} s = {note}")
        print(f"  (per-run figures measured on groups of {stages.group} seeds; the batched path evaluates a "
              f"condition's seeds together, so the paper's groups of {bb.PAPER_SEEDS} cost less per run)")
    else:
        stage_b = stage_p = 0.0
        print("  stages: not measured (left out of the totals)")
    total_b = train_b + stage_b

    jobs_s = [job_seconds(r["sb3"], 1) for r in res.values() for _ in range(bb.PAPER_STRENGTHS * bb.PAPER_SEEDS)]
    sb3_loads = lpt_loads(jobs_s, cores)
    total_s = max(sb3_loads) + stage_p
    print(f"  SB3 path: {len(jobs_s)} runs one per core {max(sb3_loads):.0f} s (LPT) + stages per run "
          f"{stage_p:.0f} s = {total_s:.0f} s ({total_s / 3600:.2f} h)")

    flops, updates = study_flops(roofs, n_ev + n_sh * len(radii))
    roof_core = {algo: r["flops"] / r["t_mm"] for algo, r in roofs.items()}
    floor = floor_seconds(flops, roof_core, cores)
    print(f"  FLOP floor: {sum(flops.values()) / 1e12:.1f} TFLOP of matmuls (updates: "
          + ", ".join(f"{a.upper()} {updates[a]} per seed x {roofs[a]['flops'] / 1e6:.1f} MFLOP per {K_BATCHED} seeds"
                      for a in flops)
          + f"; actor forwards while acting, in training evaluations and in the stages' "
            f"{n_ev + n_sh * len(radii)} reaches per run) at the per-algorithm roofs "
          + ", ".join(f"{a.upper()} {roof_core[a] / 1e9:.1f}" for a in flops)
          + f" GFLOP/s per core x {cores} cores = {floor:.0f} s")
    print("  (updates counted as the trainer runs them: a phase after each rollout that ends past "
          "learning_starts; no actor forward during the warm-up)")

    ratio = total_b / floor
    print(f"\n  batched end to end (training makespan + stages): {total_b:.0f} s = {total_b / 3600:.2f} h")
    print(f"  end to end / FLOP floor     {ratio:8.2f}x   target <= {TARGET_FLOOR}x: {verdict(ratio <= TARGET_FLOOR)}; "
          f"stretch <= {STRETCH_FLOOR}x: {verdict(ratio <= STRETCH_FLOOR)}")
    sr = total_s / total_b
    print(f"  SB3 path / batched          {sr:8.2f}x   target >= {TARGET_SB3_RATIO:g}x: {verdict(sr >= TARGET_SB3_RATIO)}")
    if stages is not None:
        share = stage_b / total_b
        print(f"  stages' share of the study  {share:8.2%}   target <= {TARGET_STAGE_SHARE:.0%}: "
              f"{verdict(share <= TARGET_STAGE_SHARE)}")
    for algo in ("td3", "ddpg"):
        r = roofs[algo]
        frac = r["t_mm"] / r["t_update"]
        print(f"  {algo.upper():<4} update roof fraction   {frac:8.1%}   target >= {TARGET_ROOF[algo]:.0%}: "
              f"{verdict(frac >= TARGET_ROOF[algo])}   (update {r['t_update'] * 1e3:.2f} ms, "
              f"its matmuls alone {r['t_mm'] * 1e3:.2f} ms)")


def measure_roofs(reps: int) -> dict[str, dict[str, float]]:
    """bench_backends' roof child for TD3 and DDPG: K=32, batch 128."""
    out = {}
    for algo in ("td3", "ddpg"):
        out[algo] = bb._child(["roof", algo, K_BATCHED, 128, reps])
        r = out[algo]
        print(f"  roof {algo.upper():<4} update {r['t_update'] * 1e3:6.2f} ms, matmuls alone {r['t_mm'] * 1e3:6.2f} ms, "
              f"{r['flops'] / 1e6:.1f} MFLOP per update of {K_BATCHED} seeds", flush=True)
    return out


STAGE_LINE = re.compile(r"^Running stage '([^']+)'")


def stage_seconds(events: list[tuple[float, str]], end: float) -> dict[str, float]:
    """Seconds of each DVC stage from (time, output line) events: a stage lasts from its "Running stage"
    line to the next one's (the last to ``end``)."""
    starts = [(t, m.group(1)) for t, line in events if (m := STAGE_LINE.match(line))]
    return {name: (starts[i + 1][0] if i + 1 < len(starts) else end) - t for i, (t, name) in enumerate(starts)}


def _timed_stream(cmd: list[str], env: dict[str, str]) -> tuple[int, list[str], dict[str, float]]:
    """Run ``cmd``, reading its merged output line by line: (exit status, its lines, seconds per DVC stage)."""
    events: list[tuple[float, str]] = []
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env) as proc:
        assert proc.stdout is not None
        for line in proc.stdout:
            events.append((time.perf_counter(), line.rstrip("\n")))
        code = proc.wait()
    return code, [line for _, line in events], stage_seconds(events, time.perf_counter())


def fresh_clone(repo: Path, target_s: float = 300.0) -> dict[str, float]:
    """A newcomer's first report, timed: ``git clone`` of ``repo`` into a temp dir, ``make setup``, ``make run``.

    Prints and returns the seconds of each part and the total against ``target_s`` (issue: five minutes,
    setup included), then removes the clone. pip installs from its own cache and wheel folder as it would
    for the user; the pipeline runs the committed params.yaml (the quick profile).
    """
    import shutil
    import subprocess
    import tempfile

    root = Path(tempfile.mkdtemp(prefix="armrepro-fresh-"))
    clone = root / "repo"
    times: dict[str, float] = {}
    try:
        for part, cmd in (("clone", ["git", "clone", "--quiet", str(repo), str(clone)]),
                          ("make setup", ["make", "-C", str(clone), "setup"]),
                          ("make run", ["make", "-C", str(clone), "run"])):
            t0 = time.perf_counter()
            code, lines, stages = _timed_stream(cmd, {**os.environ, "DVC_NO_ANALYTICS": "1", "MPLBACKEND": "Agg"})
            times[part] = time.perf_counter() - t0
            if code != 0:
                raise SystemExit(f"fresh clone: {part} failed (exit {code}): " + " | ".join(lines[-3:]))
            print(f"  {part:<12}{times[part]:>8.1f} s", flush=True)
            for name, sec in stages.items():  # make run: DVC's stages, from its "Running stage" lines
                print(f"    {name:<18}{sec:>8.1f} s", flush=True)
        report = next((clone / "outputs").glob("*/*/report.md"), None)
        if report is None:
            raise SystemExit("fresh clone: make run wrote no outputs/<profile>/<backend>/report.md")
        total = sum(times.values())
        times["total"] = total
        print(f"  {'total':<12}{total:>8.1f} s   target <= {target_s:.0f} s: {verdict(total <= target_s)}   "
              f"(report: {report.relative_to(clone)})")
    finally:
        shutil.rmtree(root, ignore_errors=True)
    return times


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--profile", default="quick", help="profile of the end-to-end part (smoke for a fast check)")
    ap.add_argument("--quick-backend", choices=["batched", "sb3"], default="batched")
    ap.add_argument("--skip-quick", action="store_true", help="leave the end-to-end part out")
    ap.add_argument("--sb3-steps", type=int, default=2000)
    ap.add_argument("--batched-steps", type=int, default=1000, help="steps per seed")
    ap.add_argument("--roof-reps", type=int, default=30)
    ap.add_argument("--eval-reaches", type=int, default=10)
    ap.add_argument("--skip-paper", action="store_true", help="leave the paper projection out")
    ap.add_argument("--stage-seeds", type=int, default=4, help="smoke seeds per algorithm for the stage timing")
    ap.add_argument("--fresh-clone", action="store_true",
                    help="only time a newcomer's first report: clone this repository, make setup, make run")
    a = ap.parse_args(argv)
    if a.fresh_clone:
        print(f"machine: {bs.cpu_model()}, {os.cpu_count()} cores, load average {load_avg()} at the start; "
              f"commit {git_commit()}\nfresh clone: git clone, make setup, make run (quick profile)")
        fresh_clone(Path(__file__).resolve().parents[1])
        return

    import torch

    print(f"machine: {bs.cpu_model()}, {os.cpu_count()} cores, load average {load_avg()} at the start; "
          f"torch {torch.__version__}; commit {git_commit()}")

    e2e = None
    if not a.skip_quick:
        print(f"\nend to end: profile {a.profile}, backend {a.quick_backend}, the dvc.yaml commands in a temp dir")
        t0 = time.perf_counter()
        e2e = run_end_to_end(a.profile, a.quick_backend)
        print(f"  {'total':<15}{time.perf_counter() - t0:>9.1f} s   ({e2e[1]} runs)")

    n_ev, n_sh, radii, _ = stage_settings()
    print(f"\nstages on N runs (params.yaml: evaluate {n_ev} reaches, shrink-target {n_sh} reaches x "
          f"{len(radii)} radii), 1 job, batched vs per run")
    stages = measure_stages(a.stage_seeds)
    print(f"  {stages.n_runs} runs; tables equal reach for reach: yes")
    for mode, d in (("batched", stages.batched), ("per-run", stages.per_run)):
        print(f"  {mode:<8} evaluate {d['evaluate']:6.2f} s, shrink-target {d['shrink-target']:6.2f} s = "
              f"{stages.per_run_s(mode):.3f} s per run")
    same = same_eval_cost_as_paper()
    print(f"  smoke runs evaluate at the paper's cost per reach (same nets, env, arm; fixed-length reaches): "
          f"{'yes' if same else 'NO: the configs differ beyond the budget'}")

    if not a.skip_paper:
        print(f"\npaper settings per condition, one 1-thread process per measurement (SB3 {a.sb3_steps} steps, "
              f"batched {a.batched_steps} steps per seed, {a.eval_reaches} evaluation reaches)")
        res = measure_conditions(a.sb3_steps, a.batched_steps, a.eval_reaches)
        roofs = measure_roofs(a.roof_reps)
        project(res, roofs, stages, e2e)

    print(f"\nload average {load_avg()} at the end")


if __name__ == "__main__":
    main()
