"""scripts/man.py (make man): one roff page per command, saying what --help says."""
import importlib.util
import os

from smoothcli.cli.main import cli

SCRIPT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "scripts", "man.py")


def test_a_man_page_per_command(tmp_path):
    spec = importlib.util.spec_from_file_location("man_script", SCRIPT)
    man = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(man)
    paths = man.write_pages(str(tmp_path))
    commands = cli.list_commands(None)
    assert sorted(os.listdir(tmp_path)) == sorted(["smoothcli.1", *(f"smoothcli-{c}.1" for c in commands)])
    assert len(paths) == len(commands) + 1 and {"convert", "taubin", "metrics"} <= set(commands)
    page = (tmp_path / "smoothcli-taubin.1").read_text()
    assert page.startswith('.TH "SMOOTHCLI TAUBIN" "1"') and ".SH OPTIONS" in page
    assert "\\fB--pass-band KPB\\fR" in page and "\\fB--update\\fR" in page
    top = (tmp_path / "smoothcli.1").read_text()
    assert all(f"\\fB{c}\\fR" in top for c in commands)
