"""Two versions of the package timed side by side in one process: the vector env's step, per env-step.

    .venv/bin/python -m baselines.side_by_side REV_A REV_B [--n 1024] [--cable rigid] [--copy]
        [--steps 120] [--threads 1 2] [--repeats 9]

How the README's "side by side" figures of issue 11 are measured.  This
machine's speed moves by up to 2x between minutes, so two versions are only
compared in the same minute: each revision's ``cpmmc_gym`` is extracted with
``git archive`` (``WORKTREE``: the working tree's) into a cache directory,
renamed ``cpmmc_<rev>`` (the package imports itself relatively; its C
callables' symbol names renamed too, :func:`_own_symbols`), and both are
imported into this process.  Each makes a native vector env of ``--n`` envs
under the gravity action at q_d(0); every repeat times one block of
``--steps`` steps from a reset of each version in turn, the order reversed
on every other repeat; the table gives the medians and REV_A / REV_B.  With
``--steps`` beyond a trial's end (about 145 steps under this action) every
block holds one trial end.  The largest differences of the two versions'
observations and rewards over the first block are printed too: renamed
copies of the same code may differ in the last bit (LLVM regroups under
'reassoc' differently), so these say "the same to rounding", not more.

The extracted copies stay in ``~/.cache/cpmmc_gym/side_by_side_v2`` with their
numba caches, so a second run of the same revisions compiles nothing; the
``WORKTREE`` copy loses its caches whenever a source file changed (numba's
cache of a kernel does not see an edit of a kernel it calls in another file).
"""

from __future__ import annotations

import argparse
import importlib
import io
import os
import shutil
import subprocess
import sys
import tarfile
import time
import warnings

import numpy as np

# v2: the copies with symbol names of their own (_own_symbols); a cache of copies made before would call
# symbols no longer registered
CACHE = os.path.expanduser("~/.cache/cpmmc_gym/side_by_side_v2")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _own_symbols(package_dir: str, name: str) -> None:
    """Give the copy's C callables symbol names of its own (``"cpmmc_gym_..."`` -> ``"<name>_..."``).

    The block kernels are C callables that numba kernels call by a global symbol name (``add_symbol``);
    two copies under the same names would both call the one registered last, and a comparison of two
    versions of a block kernel would time one of them twice.  Files left unchanged keep their times.
    """
    for folder, _, files in os.walk(package_dir):
        for file in files:
            if file.endswith(".py"):
                path = os.path.join(folder, file)
                with open(path) as f:
                    text = f.read()
                renamed = text.replace('"cpmmc_gym_', f'"{name}_')
                if renamed != text:
                    stat = os.stat(path)
                    with open(path, "w") as f:
                        f.write(renamed)
                    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))  # numba's cache keys on the time


def _sources_differ(a: str, b: str) -> bool:
    """Whether the files of two package trees (their caches apart) differ in name or content."""
    def sources(root):
        out = {}
        for folder, dirs, files in os.walk(root):
            dirs[:] = [d for d in dirs if d != "__pycache__"]
            for file in files:
                path = os.path.join(folder, file)
                with open(path, "rb") as f:
                    out[os.path.relpath(path, root)] = f.read()
        return out

    return sources(a) != sources(b)


def extract(rev: str) -> str:
    """The name of an importable copy of revision ``rev``'s package (``WORKTREE``: the working tree's)."""
    os.makedirs(CACHE, exist_ok=True)
    if rev == "WORKTREE":
        name = "cpmmc_worktree"
        dest = os.path.join(CACHE, name)
        tmp = os.path.join(CACHE, ".tmp_worktree")
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.copytree(os.path.join(ROOT, "cpmmc_gym"), tmp, ignore=shutil.ignore_patterns("__pycache__"))
        _own_symbols(tmp, name)
        # numba's cache of a kernel does not see an edit of a kernel it calls in another file (a C callable
        # of integrator.py compiled from closed_form.py's code, say): so when any file of the tree changed
        # since the last copy, the copy's caches all go, and it compiles afresh
        if not os.path.isdir(dest) or _sources_differ(tmp, dest):
            shutil.rmtree(dest, ignore_errors=True)
            os.replace(tmp, dest)
        else:
            shutil.rmtree(tmp)
        return name
    sha = subprocess.run(["git", "rev-parse", "--short=10", rev], cwd=ROOT, check=True, capture_output=True,
                         text=True).stdout.strip()
    name = f"cpmmc_{sha}"
    dest = os.path.join(CACHE, name)
    if not os.path.isdir(dest):
        data = subprocess.run(["git", "archive", sha, "cpmmc_gym"], cwd=ROOT, check=True, capture_output=True).stdout
        tmp = os.path.join(CACHE, f".tmp_{sha}")
        shutil.rmtree(tmp, ignore_errors=True)
        with tarfile.open(fileobj=io.BytesIO(data)) as tar:
            tar.extractall(tmp)
        _own_symbols(os.path.join(tmp, "cpmmc_gym"), name)
        os.replace(os.path.join(tmp, "cpmmc_gym"), dest)
        shutil.rmtree(tmp, ignore_errors=True)
    return name


def make_env(name: str, n: int, cable: str, copy: bool):
    """A vector env of package copy ``name`` and its constant action (the gravity vector at q_d(0))."""
    vector_env = importlib.import_module(f"{name}.envs.vector_env")
    env = vector_env.CPMMCVectorEnv(num_envs=n, record_log=True, copy=copy, cable=cable)
    env.reset(seed=0)
    action = np.tile(env.model.gravity_vector(env.joint_reference.q[0]), (n, 1))
    env.step(action)  # compiles (or loads) the kernels
    return env, action


def block(env, action, steps: int, record: list | None = None) -> float:
    """Nanoseconds per env-step of ``steps`` steps from a reset (``record``: keep the outputs)."""
    obs, _ = env.reset(seed=0)
    if record is not None:
        record.append(np.array(obs))
    t0 = time.perf_counter()
    for _ in range(steps):
        out = env.step(action)
        if record is not None:
            record.append((np.array(out[0]), np.array(out[1])))
    return (time.perf_counter() - t0) / steps / env.num_envs * 1e9


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m baselines.side_by_side", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("rev_a")
    p.add_argument("rev_b")
    p.add_argument("--n", type=int, default=1024, help="envs of the vector env")
    p.add_argument("--cable", choices=("rigid", "elastic"), default="rigid")
    p.add_argument("--copy", action="store_true", help="copy=True (Gymnasium's default) instead of copy=False")
    p.add_argument("--steps", type=int, default=120, help="steps per timed block, from a reset")
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="numba thread counts")
    p.add_argument("--repeats", type=int, default=9)
    args = p.parse_args(argv)
    import numba

    warnings.filterwarnings("ignore", message=".*Overriding environment.*")
    sys.path.insert(0, CACHE)
    names = [extract(args.rev_a), extract(args.rev_b)]
    if names[0] == names[1]:
        raise SystemExit("rev_a and rev_b are the same revision")
    envs = {}
    for name in names:
        t0 = time.perf_counter()
        envs[name] = make_env(name, args.n, args.cable, args.copy)
        print(f"{name}: ready in {time.perf_counter() - t0:.1f} s", flush=True)
    runs = {name: [] for name in names}
    for name in names:
        block(*envs[name], args.steps, runs[name])
    d_obs = max(float(np.max(np.abs(a[0] - b[0]))) for a, b in zip(runs[names[0]][1:], runs[names[1]][1:]))
    d_rew = max(float(np.max(np.abs(a[1] - b[1]))) for a, b in zip(runs[names[0]][1:], runs[names[1]][1:]))
    print(f"N = {args.n}, {args.cable}, copy={args.copy}, blocks of {args.steps} steps, {args.repeats} repeats; "
          f"largest difference over the first block: observations {d_obs:.3g}, rewards {d_rew:.3g}")
    print(f"| numba threads | {names[0]} [ns/env-step] | {names[1]} [ns/env-step] | {args.rev_a} / {args.rev_b} |")
    print("|---|---|---|---|")
    for threads in args.threads:
        numba.set_num_threads(threads)
        times = {name: [] for name in names}
        for r in range(args.repeats):
            for name in (names if r % 2 == 0 else names[::-1]):
                times[name].append(block(*envs[name], args.steps))
        med = {name: float(np.median(v)) for name, v in times.items()}
        print(f"| {threads} | {med[names[0]]:.0f} | {med[names[1]]:.0f} | {med[names[0]] / med[names[1]]:.3f}x |",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
