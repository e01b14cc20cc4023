#!/usr/bin/env python3
"""A/B of GI's time on an opaque scene without textures (`benches/opaque_scene.rs`) between a
base commit (by default the build before texture coordinates and alpha masks) and the working
tree: both built with the same profile into the same target directory, run one after the
other in alternating order (ABBA) for several rounds, each run's GI ms the median of its
blocks; the ratio working tree / base per round, then median (min–max) over rounds.

    python3 benches/ab_opaque.py [--base COMMIT] [--rounds N] [--blocks N]

Needs git and cargo; leaves a worktree of the base commit under the system's temp folder.
"""

import argparse
import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
BENCH = "opaque_scene"


# One target directory for both builds (CARGO_TARGET_DIR, or this tree's): the dependencies
# build once, and the two trees' crates, at different paths, do not overwrite each other.
TARGET = os.environ.get("CARGO_TARGET_DIR", str(ROOT / "target"))


def build(tree):
    """Builds the bench in `tree`; returns its executable."""
    out = subprocess.run(
        ["cargo", "bench", "--profile", "dev", "--bench", BENCH, "--no-run",
         "--message-format=json"],
        cwd=tree, check=True, stdout=subprocess.PIPE, text=True,
        env={**os.environ, "CARGO_TARGET_DIR": TARGET},
    ).stdout
    for line in out.splitlines():
        message = json.loads(line)
        if message.get("reason") == "compiler-artifact" and message.get("executable") \
                and message["target"]["name"] == BENCH:
            return message["executable"]
    sys.exit(f"no executable for {BENCH} in {tree}")


def base_tree(commit):
    """A worktree of `commit` with this tree's bench (which uses only what both builds have)."""
    tree = pathlib.Path(tempfile.gettempdir()) / f"bevy_traced_gi_ab_{commit}"
    if not tree.exists():
        subprocess.run(["git", "worktree", "add", "--detach", str(tree), commit], cwd=ROOT,
                       check=True)
    bench = tree / "benches" / f"{BENCH}.rs"
    bench.write_text((ROOT / "benches" / f"{BENCH}.rs").read_text())
    manifest = tree / "Cargo.toml"
    text = manifest.read_text()
    if f'name = "{BENCH}"' not in text:
        manifest.write_text(text + f'\n[[bench]]\nname = "{BENCH}"\nharness = false\n')
    return tree


def run(executable, blocks):
    """One run: the median of its blocks' GI ms, and its rays' scaling."""
    out = subprocess.run([executable, "--blocks", str(blocks)], check=True,
                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                         cwd=ROOT).stdout
    gi = [float(l.split()[1]) for l in out.splitlines() if l.startswith("gi_ms ")]
    scaling = [float(l.split()[1]) for l in out.splitlines() if l.startswith("rays_scaling ")]
    return statistics.median(gi), scaling[0]


def spread(values):
    return f"{statistics.median(values):.3f} ({min(values):.3f}–{max(values):.3f})"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="c6d3b61")
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--blocks", type=int, default=3)
    args = parser.parse_args()
    executables = {"base": build(base_tree(args.base)), "head": build(ROOT)}
    results = {"base": [], "head": []}
    for r in range(args.rounds):
        order = ["base", "head"] if r % 2 == 0 else ["head", "base"]
        for name in order:
            results[name].append(run(executables[name], args.blocks))
            print(f"round {r + 1} {name}: GI {results[name][-1][0]:.2f} ms, "
                  f"8/4 rays {results[name][-1][1]:.2f}", flush=True)
    ratios = [h[0] / b[0] for h, b in zip(results["head"], results["base"])]
    print(f"base {args.base}: GI ms {spread([g for g, _ in results['base']])}, "
          f"8/4 rays {spread([s for _, s in results['base']])}")
    print(f"head: GI ms {spread([g for g, _ in results['head']])}, "
          f"8/4 rays {spread([s for _, s in results['head']])}")
    print(f"head / base per round: {spread(ratios)}; sorted: "
          + ", ".join(f"{r:.3f}" for r in sorted(ratios)))


if __name__ == "__main__":
    main()
