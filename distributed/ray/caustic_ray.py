#!/usr/bin/env python3
"""Render a Caustic pppm, pt, bdpt or vcm render as slices of passes on a Ray cluster.

Every slice is a Ray task that runs `caustic render --passes A..B --checkpoint ...` and returns the slice's
checkpoint; the driver keeps each one under --work as it arrives, merges what it has into the outputs now and
then (`caustic merge --partial`), and merges them all at the end. Slices are deterministic, so a task that is
retried (its worker killed, its node lost) returns the same bytes, and the merged image is the one a single
`caustic render --passes N` makes, bit for bit.

    python3 caustic_ray.py SCENE --passes 256 --slices 32 -o out.exr [--address HOST:PORT] [-- CAUSTIC OPTIONS]

The scene file (and what it refers to) and the caustic binary must be at the same paths on every node, as on
a shared file system; see README.md.
"""

import argparse
import ctypes
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import ray


class SliceCrashed(RuntimeError):
    """The renderer of a slice died or failed for a reason a retry may not meet again."""


class SliceRejected(RuntimeError):
    """The renderer refused its input (exit status 2): a retry would be refused too."""


def _die_with_parent():
    """A function for the child of a fork that makes the kernel kill it when its parent dies, so that a killed
    worker leaves no orphan rendering on. libc is loaded here, before the fork: the child of a fork in a
    threaded process should not load libraries."""
    if not sys.platform.startswith("linux"):
        return None
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    return lambda: libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


@ray.remote(num_cpus=1, max_retries=4, retry_exceptions=[SliceCrashed])
def render_slice(caustic, scene, start, end, options, cwd, threads):
    """Renders passes start..end and returns (start, end, the slice's checkpoint bytes)."""
    with tempfile.TemporaryDirectory(prefix="caustic-slice-") as tmp:
        checkpoint = os.path.join(tmp, "slice.ckpt")
        command = [caustic, "render", scene, "--passes", f"{start}..{end}", "--checkpoint", checkpoint,
                   "-o", os.path.join(tmp, "slice.exr"), "--quiet", "--threads", str(threads)] + options
        done = subprocess.run(command, cwd=cwd, capture_output=True, text=True, preexec_fn=_die_with_parent())
        if done.returncode == 2:
            raise SliceRejected(f"slice {start}..{end}: {done.stderr.strip()}")
        if done.returncode != 0:
            raise SliceCrashed(f"slice {start}..{end} failed with status {done.returncode}: {done.stderr.strip()}")
        with open(checkpoint, "rb") as f:
            return start, end, f.read()


def slices(passes, count):
    """count ranges of passes covering 0..passes, as even as whole passes allow."""
    count = max(1, min(count, passes))
    bounds = [passes * i // count for i in range(count + 1)]
    return [(a, b) for a, b in zip(bounds, bounds[1:])]


def merge(caustic, parts, outputs, partial, checkpoint=None):
    command = [caustic, "merge", *parts, "--quiet"]
    for o in outputs:
        command += ["-o", o]
    if partial:
        command.append("--partial")
    if checkpoint:
        command += ["--checkpoint", checkpoint]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"error: {' '.join(command)}: {done.stderr.strip()}")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("scene", help="scene file (.toml, .gltf, .glb, .obj)")
    p.add_argument("--passes", type=int, required=True, help="passes in all (pt: samples per pixel)")
    p.add_argument("--slices", type=int, default=16, help="Ray tasks to cut the passes into (default 16)")
    p.add_argument("--integrator", choices=["pppm", "pt", "bdpt", "vcm"], default="pppm")
    p.add_argument("-o", "--output", action="append", required=True, help="output image (.exr or .png); may repeat")
    p.add_argument("--address", default=None,
                   help="Ray cluster to join (HOST:PORT, or 'auto' for one started here with `ray start`); "
                        "default: a local cluster of this process")
    p.add_argument("--caustic", default=os.environ.get("CAUSTIC", shutil.which("caustic") or "caustic"),
                   help="the caustic binary, at this path on every node (default: $CAUSTIC, or caustic on PATH)")
    p.add_argument("--work", default=None, help="directory for the slices' checkpoints (default: OUTPUT.parts)")
    p.add_argument("--checkpoint", default=None, help="also write the merged checkpoint here")
    p.add_argument("--merge-every", type=float, default=10.0,
                   help="seconds between merges of the slices done so far into the outputs (default 10)")
    p.add_argument("--threads", type=int, default=1, help="threads of each slice's renderer (default 1, one CPU a task)")
    p.epilog = "Options after -- go to every slice's `caustic render` (for example --resolution, --photons, --seed)."
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)
    a = p.parse_args(argv[:cut])
    options = argv[cut + 1:]
    if a.passes < 1:
        sys.exit("error: --passes must be at least 1")
    caustic = os.path.abspath(a.caustic) if os.path.exists(a.caustic) else a.caustic
    scene = os.path.abspath(a.scene)
    outputs = [os.path.abspath(o) for o in a.output]
    work = os.path.abspath(a.work or outputs[0] + ".parts")
    os.makedirs(work, exist_ok=True)
    options = ["--integrator", a.integrator] + options

    ray.init(address=a.address, log_to_driver=False)
    started = time.monotonic()
    ranges = slices(a.passes, a.slices)
    pending = {render_slice.options(num_cpus=a.threads).remote(caustic, scene, s, e, options, os.getcwd(), a.threads): (s, e)
               for s, e in ranges}
    parts, last_merge, passes_done = [], started, 0
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        ref = ready[0]
        s, e = pending.pop(ref)
        try:
            _, _, data = ray.get(ref)
        except Exception as err:  # a slice that failed after its retries, or was refused
            cause = getattr(err, "cause", None) or err
            sys.exit(f"error: slice {s}..{e}: {cause}")
        path = os.path.join(work, f"slice-{s:08d}-{e:08d}.ckpt")
        with open(path + ".tmp", "wb") as f:
            f.write(data)
        os.replace(path + ".tmp", path)
        parts.append(path)
        passes_done += e - s
        elapsed = time.monotonic() - started
        print(json.dumps({"slice": f"{s}..{e}", "slices_done": len(parts), "slices": len(ranges),
                          "passes_done": passes_done, "passes": a.passes, "seconds": round(elapsed, 3)}), flush=True)
        if pending and time.monotonic() - last_merge >= a.merge_every:
            merge(caustic, parts, outputs, partial=True)
            last_merge = time.monotonic()
    merge(caustic, sorted(parts), outputs, partial=False, checkpoint=a.checkpoint)
    print(json.dumps({"merged": outputs, "passes": a.passes, "slices": len(ranges),
                      "seconds": round(time.monotonic() - started, 3)}), flush=True)


if __name__ == "__main__":
    main()
