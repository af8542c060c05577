"""
setuptools entry point: the metadata is in setup.cfg. The only code here puts the RL Zoo startup
hook (``sb3_dfp_zoo.pth`` and, for Pythons that drop ``.pth`` import lines, ``sb3_dfp_zoo.start``)
at the top of site-packages, for wheels and editable installs alike.
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.command.editable_wheel import editable_wheel

STARTUP_FILES = [Path("startup") / name for name in ("sb3_dfp_zoo.pth", "sb3_dfp_zoo.start")]


class BuildWithStartupHook(build_py):
    """A wheel: the startup files go to the top of the build, which is the top of site-packages."""

    def run(self) -> None:
        super().run()
        if not self.editable_mode:
            for path in STARTUP_FILES:
                self.copy_file(str(path), str(Path(self.build_lib) / path.name))


class EditableWithStartupHook(editable_wheel):
    """An editable install: the startup files go to the top of the editable wheel."""

    def _run_build_commands(self, dist_name, unpacked_wheel, build_lib, tmp_dir):  # type: ignore[no-untyped-def]
        outputs = super()._run_build_commands(dist_name, unpacked_wheel, build_lib, tmp_dir)
        for path in STARTUP_FILES:
            shutil.copy(path, Path(unpacked_wheel) / path.name)
        return outputs


setup(cmdclass={"build_py": BuildWithStartupHook, "editable_wheel": EditableWithStartupHook})
