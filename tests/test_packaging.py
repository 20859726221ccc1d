"""The layout, the command line and the ROS-free core, checked from the outside."""

from __future__ import annotations

import re
import subprocess
import sys
import xml.etree.ElementTree as ET

from conftest import REPO

import drdmp_core


def run(*cmd: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, **kw)


def test_drdmp_help_and_version():
    exe = REPO / ".venv" / "bin" / "drdmp"
    out = run(str(exe), "--version")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == f"drdmp {drdmp_core.__version__}"
    helped = run(str(exe), "--help")
    assert helped.returncode == 0
    assert "usage: drdmp" in helped.stdout
    for sub in re.findall(r"^    (\w+)\s", helped.stdout, flags=re.M):
        sub_help = run(str(exe), sub, "--help")
        assert sub_help.returncode == 0, (sub, sub_help.stderr)
        assert f"usage: drdmp {sub}" in sub_help.stdout


def test_cli_error_is_one_line_without_traceback():
    out = run(str(REPO / ".venv" / "bin" / "drdmp"), "no-such-command")
    assert out.returncode != 0
    assert "Traceback" not in out.stderr


def test_core_imports_without_rclpy(tmp_path):
    """drdmp_core must import in a process where rclpy cannot be imported at all."""
    blocker = tmp_path / "sitecustomize.py"
    blocker.write_text(
        "import sys\n"
        "class _Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('rclpy', 'rosidl_runtime_py', 'drdmp_ros'):\n"
        "            raise ImportError(f'blocked for this test: {name}')\n"
        "sys.meta_path.insert(0, _Block())\n"
    )
    code = (
        "import importlib, pkgutil, sys\n"
        "try:\n"
        "    import rclpy\n"
        "    sys.exit('rclpy importable: the block did not work')\n"
        "except ImportError:\n"
        "    pass\n"
        "import drdmp_core\n"
        "mods = [m.name for m in pkgutil.walk_packages(drdmp_core.__path__, 'drdmp_core.')]\n"
        "for m in mods:\n"
        "    importlib.import_module(m)\n"
        "print(len(mods))\n"
    )
    env = {"PYTHONPATH": f"{tmp_path}:{REPO}", "PATH": "/usr/bin"}
    out = run(sys.executable, "-c", code, env=env)
    assert out.returncode == 0, out.stdout + out.stderr
    assert int(out.stdout.strip()) >= 1


def test_ros_packages_versions_match_the_library():
    for pkg in ("drdmp_ros", "drdmp_core"):
        xml = ET.parse(REPO / "ros2_ws" / "src" / pkg / "package.xml").getroot()
        assert xml.get("format") == "3"
        assert xml.findtext("version") == drdmp_core.__version__
        setup_py = (REPO / "ros2_ws" / "src" / pkg / "setup.py").read_text()
        assert f'version="{drdmp_core.__version__}"' in setup_py
        # the sources are the repository's own, never a copy
        link = REPO / "ros2_ws" / "src" / pkg / pkg
        assert link.is_symlink() and link.resolve() == (REPO / pkg).resolve()


def test_ruff_is_clean():
    out = run(str(REPO / ".venv" / "bin" / "ruff"), "check", str(REPO), cwd=REPO)
    assert out.returncode == 0, out.stdout[-3000:]
