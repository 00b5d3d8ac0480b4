"""The Blender command line (`-b --factory-startup --python SCRIPT -- ARGS`, `--version`) over the bpy module.

This machine has Blender as the bpy wheel, not as a binary; this lets the tests drive render_blender's
`blender=PATH` mode (one subprocess per batch, its stdout protocol) with the real Blender inside.
Each invocation appends a line to $PA_BLENDER_LOG, so the tests can count processes.
$PA_BLENDER_CRASH_ONCE=FILE: the first job to start rendering (in any process: FILE marks it done)
dies of SIGSEGV, as a Blender binary does on some files, so the tests see the "Blender died" path.
"""

import os
import runpy
import sys

argv = sys.argv[1:]
log = os.environ.get("PA_BLENDER_LOG")
if log:
    with open(log, "a") as f:
        f.write(" ".join(argv) + "\n")
import bpy  # noqa: E402

if "--version" in argv:
    print(f"Blender {bpy.app.version_string}")
    sys.exit(0)
script = argv[argv.index("--python") + 1]
rest = argv[argv.index("--") + 1:] if "--" in argv else []
sys.argv = ["blender", *argv[:argv.index("--") + 1], *rest] if "--" in argv else ["blender", *argv]
crash = os.environ.get("PA_BLENDER_CRASH_ONCE")
if crash:
    import signal

    from phong_pipeline.workers import blender

    original = blender.render_job_bpy

    def render_job_bpy(job):
        try:
            fd = os.open(crash, os.O_CREAT | os.O_EXCL | os.O_WRONLY)  # only the first job ever
        except FileExistsError:
            return original(job)
        os.write(fd, job["blend"].encode())
        os.close(fd)
        os.kill(os.getpid(), signal.SIGSEGV)

    blender.render_job_bpy = render_job_bpy
    sys.path.insert(0, os.path.dirname(script))
    blender.script_main(rest)
    sys.stdout.flush()
    os._exit(0)
runpy.run_path(script, run_name="__main__")
