"""Stopping a local process pool at once must not hang the interpreter at exit.

A worker terminated while it writes a result leaves half a message in the pool's result pipe: the
manager thread then waits for the rest, and the interpreter joins that thread at exit (a CI run
printed its summary and never ended).  The half message is written by hand here; the child process
must exit within seconds."""

import subprocess
import sys
import textwrap

CHILD = textwrap.dedent("""
    import os, struct, sys
    sys.path.insert(0, {root!r})
    from fokker_planck.executors import LocalExecutor
    ex = LocalExecutor(2)
    assert ex.submit(abs, -3).result() == 3  # the workers exist
    w = ex._result_queue._writer
    os.write(w.fileno(), struct.pack("!i", 10000) + b"half")  # a result cut off mid-write
    ex.stop()
    print("stopped", flush=True)
""")


def test_a_stopped_pool_with_a_half_written_result_lets_the_interpreter_exit():
    from pathlib import Path

    root = str(Path(__file__).resolve().parent.parent)
    p = subprocess.run([sys.executable, "-c", CHILD.format(root=root)], capture_output=True, text=True, timeout=20)
    assert p.returncode == 0 and "stopped" in p.stdout, p.stderr[-2000:]
