"""Run each test file in its own pytest process (the README's test command).

numba/LLVM aborted a long single process after many distinct compiled scene variants (an unresolved
numba issue, see docs/performance.md); one process per file keeps every file well below that and
keeps the suite's result independent of file order. Extra arguments go to every pytest call.
"""

import glob
import os
import subprocess
import sys
import time


def main(argv):
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.dirname(here)
    files = sorted(glob.glob(os.path.join(here, "test_*.py")))
    files += sorted(glob.glob(os.path.join(root, "plugins", "*", "tests", "test_*.py")))
    failed = []
    t0 = time.time()
    for f in files:
        rel = os.path.relpath(f, root)
        t = time.time()
        rc = subprocess.call([sys.executable, "-m", "pytest", "-q", rel, *argv], cwd=root)
        print(f"== {rel}: {'ok' if rc in (0, 5) else 'FAILED rc=%d' % rc} ({time.time() - t:.0f} s)", flush=True)
        if rc not in (0, 5):  # 5: nothing collected (e.g. everything deselected)
            failed.append(rel)
    print(f"== {len(files) - len(failed)}/{len(files)} files passed in {time.time() - t0:.0f} s")
    if failed:
        print("== failed: " + " ".join(failed))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
