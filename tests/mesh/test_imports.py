"""The numpy mesh modules import neither torch nor the rest of scanimate."""

import subprocess
import sys

NUMPY_MODULES = ["topology", "boundary", "normals", "sampling", "subdivide", "smooth",
                 "curvature"]


def test_numpy_modules_do_not_import_torch_or_callers():
    code = ("import sys\n"
            + "".join(f"import scanimate.mesh.{m}\n" for m in NUMPY_MODULES)
            + "bad = sorted(m for m in sys.modules if m == 'torch' or m.startswith("
              "('scanimate.train', 'scanimate.synth', 'scanimate.models', 'scanimate.eval')))\n"
              "print(bad)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"
