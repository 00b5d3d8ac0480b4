"""A compressed .blend is decompressed by the client only up to a bound (README "Security and failure
behaviour").

The client reads a user's .blend for the images it names beside it (``client.side_files``). A zstd
"bomb" (160 kB that decompress to 5 GiB) stops ``phong-approx run`` at once with exit 2 and a
message naming the file and ``--max-blend-size``, the default bound being 4 GiB, and the client's
memory stays small (the file is read as a stream, a chunk at a time). The positive control: the
same file under a raised bound is read to its end (and still never held whole); the bound itself
is exact, checked on small files either side of it, and a name cut between two chunks is found.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
import zstandard
from phong_pipeline.client import side_files

# the bomb test runs `phong-approx run`; the others stream 5 GiB: neither is fast-tier work (tests/tiers.py)
TIERS = {"blender", "povray", "cluster"}

REPO = Path(__file__).resolve().parents[1]
EXE = REPO / ".venv" / "bin" / "phong-approx"
GIB = 1 << 30
# A child's own peak memory, in kB: its address space's high-water mark (VmHWM), which starts anew at
# exec. ru_maxrss would not do: Linux carries the forking parent's peak into it across exec, and the
# test process itself may be large after the rest of the suite.
PEAK = "int(next(l.split()[1] for l in open('/proc/self/status') if l.startswith('VmHWM:')))"


def zstd_blend(path: Path, size: int, body: bytes = b"") -> Path:
    """A zstd-compressed file of ``size`` bytes once decompressed: a .blend header, ``body``, zeros."""
    zeros = bytes(1 << 24)
    with open(path, "wb") as f, zstandard.ZstdCompressor(level=1).stream_writer(f) as w:
        head = b"BLENDER-v500" + body
        w.write(head)
        left = size - len(head)
        while left > 0:
            w.write(zeros[:min(left, len(zeros))])
            left -= len(zeros)
    return path


@pytest.fixture(scope="module")
def bomb(tmp_path_factory) -> Path:
    return zstd_blend(tmp_path_factory.mktemp("bomb") / "bomb.blend", 5 * GIB)


def test_a_zstd_bomb_stops_the_run_with_a_message(bomb, tmp_path):
    assert bomb.stat().st_size < 1 << 20
    env = {k: v for k, v in os.environ.items() if k != "PHONG_APPROX_SCHEDULER"}
    # the CLI's own entry point, with the client's peak memory printed as it exits
    code = (f"import atexit, sys; atexit.register(lambda: print('PEAK', {PEAK}, file=sys.stderr)); "
            "from phong_pipeline.cli import main; sys.exit(main())")
    p = subprocess.run([str(REPO / ".venv" / "bin" / "python"), "-P", "-c", code, "run", "--blend", str(bomb),
                        "--methods", "exact", "--resolution", "32x24", "--quiet", "--out", str(tmp_path / "out")],
                       capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)
    err = p.stderr
    assert p.returncode == 2, err
    assert str(bomb) in err and "--max-blend-size" in err and "4 GiB" in err, err
    peak = int(err.rsplit("PEAK", 1)[1].split()[0])
    assert 0 < peak < 1 << 20, peak  # kB: under 1 GiB, the file is 5


def test_control_a_raised_bound_reads_the_bomb_to_its_end_as_a_stream(bomb):
    code = ("import resource, sys; from phong_pipeline.client import side_files as s; "
            "n = sum(len(c) - s.OVERLAP for c in s.chunks(sys.argv[1], 6 << 30)) + s.OVERLAP; "
            f"print(n, {PEAK})")
    p = subprocess.run([str(REPO / ".venv" / "bin" / "python"), "-P", "-c", code, str(bomb)], capture_output=True,
                       text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    n, rss = map(int, p.stdout.split())
    assert n == 5 * GIB  # every byte decompressed: the bound, not the file, stopped the run
    assert 0 < rss < 1 << 20, rss  # never held whole


def test_the_bound_is_exact_and_names_across_chunks_are_found(tmp_path):
    user = tmp_path / "user"
    (user / "tex").mkdir(parents=True)
    (user / "tex" / "far.png").write_bytes(b"png")
    # the name starts a few bytes before the first chunk's end: it is cut between two reads
    pad = side_files.CHUNK - len(b"BLENDER-v500") - 6
    blend = zstd_blend(user / "f.blend", 3 * side_files.CHUNK, b"\x01" * pad + b"//tex/far.png\x00")
    size = 3 * side_files.CHUNK
    assert next(side_files.chunks(blend, size)).endswith(b"//tex/")  # cut indeed
    assert side_files.side_files(blend, size) == {"tex/far.png": user / "tex" / "far.png"}
    with pytest.raises(side_files.BlendTooLarge, match=r"--max-blend-size"):
        side_files.side_files(blend, size - 1)
    plain = user / "plain.blend"  # an uncompressed file is its own size: no bound to apply
    plain.write_bytes(b"BLENDER-v500//tex/far.png\x00" + bytes(4096))
    assert side_files.side_files(plain, 16) == {"tex/far.png": user / "tex" / "far.png"}
