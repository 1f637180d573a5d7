"""How smoothcli loads numba: in its own process (the command line) without numba's BLAS probe, which
would import scipy.linalg; elsewhere (a library in someone else's process) as numba does itself."""
import subprocess
import sys

from conftest import NEEDS_NUMBA

_KERNEL = ("import numpy as np\n"
           "from smoothcli.analysis import distance as D\n"
           "D.preload(10**6, largest=100)\n"  # loads the compiled distance kernels
           "V = np.random.default_rng(0).normal(size=(30, 3)); F = np.arange(30).reshape(-1, 3)\n"
           "d = D.ShapeIndex(V, F).distance(V + 0.1)\n"
           "from numba.np import arraymath\n"
           "print('scipy.linalg' in sys.modules, arraymath._HAVE_BLAS)\n")


def _run(code):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()


@NEEDS_NUMBA
def test_the_command_lines_process_loads_the_kernels_without_importing_scipy_linalg():
    code = ("import sys\nfrom smoothcli import _process\n_process.own()\n" + _KERNEL +
            # scipy.linalg imports as ever afterwards, and numba's np.dot still finds the BLAS
            "import scipy.linalg, numba\n"
            "f = numba.njit(lambda a, b: np.dot(a, b))\n"
            "a = np.arange(6.0).reshape(2, 3)\n"
            "print(np.array_equal(f(a, a.T), a @ a.T), scipy.linalg.det(np.eye(2)) == 1.0)\n")
    assert _run(code) == ["False", "False", "True", "True"]


@NEEDS_NUMBA
def test_a_library_process_loads_numba_as_numba_does():
    # numba's own probe ran (and found the BLAS): nothing is changed in a process smoothcli does not own
    assert _run("import sys\n" + _KERNEL)[1] == "True"


def test_the_command_line_declares_its_process_its_own():
    code = ("import sys\nfrom smoothcli.cli import main as m\nfrom smoothcli import _process\n"
            "sys.argv = ['smoothcli', '--version']\n"
            "try:\n    m.main()\nexcept SystemExit:\n    pass\n"
            "print(_process.owned(), 'numpy' in sys.modules)\n")
    assert _run(code)[-2:] == ["True", "False"]  # and --version imported no numpy for it
