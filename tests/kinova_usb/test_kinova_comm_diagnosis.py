"""The real cause of a comm layer that will not load, from stand-in libraries compiled here.

Each stand-in is a real shared object built with gcc at test time: a comm layer linking a
libusb the machine lacks, a 32-bit build, a build for another machine, a file that is not a
library, no file at all. The diagnosis opens them through the real dynamic loader.
"""

import os
import subprocess
from pathlib import Path

import pytest
from fake_kinova_sdk.build import COMM_LAYER, build_comm_layer, build_fake_sdk, gcc
from fresh_interpreter import run_python

from drivers.kinova.comm_diagnosis import CommCause, diagnose_comm_layer
from drivers.kinova.elf_info import comm_layer_names_in, elf_arch, host_arch
from drivers.kinova.sdk_errors import (
    LibusbMissing,
    SdkCommLayerMissing,
    SdkLoadError,
)
from drivers.kinova.sdk_loader import LIBRARY_NAMES, load_sdk

HERE = Path(__file__).resolve().parent
PROJECT = HERE.parents[1]
ABSENT_LIBUSB = "libusb-1.0.so.0.hapex-test-absent"
NO_SYSTEM_DIRS: tuple[str, ...] = ()


def absent_libusb(tmp_path: Path) -> Path:
    """A libusb stand-in with a soname no machine has; link against it, then it is 'gone'."""
    stub_dir = tmp_path / "linked-only"
    stub_dir.mkdir()
    (stub_dir / "usb.c").write_text("int libusb_init(void *ctx) { (void)ctx; return 0; }\n")
    lib = stub_dir / ABSENT_LIBUSB
    gcc(
        [
            "-shared",
            "-fPIC",
            f"-Wl,-soname,{ABSENT_LIBUSB}",
            "-o",
            str(lib),
            str(stub_dir / "usb.c"),
        ]
    )
    return lib


def comm_32bit(path: Path) -> Path:
    """A genuine i386 shared object (no libc needed, so no 32-bit runtime is required)."""
    src = path.parent / "comm32.c"
    src.write_text("int FakeCommLayerPresent(void) { return 1; }\n")
    gcc(["-m32", "-shared", "-fPIC", "-nostdlib", "-o", str(path), str(src)])
    return path


def comm_other_machine(path: Path, machine: int = 183) -> Path:
    """A native build whose ELF header names another machine (183: aarch64), as a Jetson
    user's x86_64 SDK looks the other way round: same class, different e_machine."""
    build_comm_layer(path)
    data = bytearray(path.read_bytes())
    data[18:20] = machine.to_bytes(2, "little")
    path.write_bytes(bytes(data))
    return path


def diagnose(sdk_dir: Path, on_path: bool, **kw):
    start = {"LD_LIBRARY_PATH": str(sdk_dir)} if on_path else {}
    return diagnose_comm_layer(
        None, sdk_dir, environ=start, started_with=start, system_dirs=NO_SYSTEM_DIRS, **kw
    )


def test_a_comm_layer_that_links_a_missing_libusb_names_libusb(tmp_path):
    build_comm_layer(tmp_path / COMM_LAYER, [str(absent_libusb(tmp_path))])
    d = diagnose(tmp_path, on_path=True)
    assert d.cause is CommCause.DEPENDENCY_MISSING
    assert d.libusb_missing
    assert d.missing_library == ABSENT_LIBUSB
    assert d.loader_message.startswith(f"{ABSENT_LIBUSB}: cannot open shared object file")
    assert d.path == str(tmp_path / COMM_LAYER)
    assert "apt install libusb-1.0-0" in d.fix()
    assert "LD_LIBRARY_PATH" not in d.fix()  # the directory is on the path: only libusb is wrong
    assert d.loader_message in d.explain()


def test_missing_libusb_and_not_on_the_path_gives_both_fixes(tmp_path):
    build_comm_layer(tmp_path / COMM_LAYER, [str(absent_libusb(tmp_path))])
    d = diagnose(tmp_path, on_path=False)
    assert d.cause is CommCause.DEPENDENCY_MISSING and d.libusb_missing
    assert not d.on_loader_path
    assert "apt install libusb-1.0-0" in d.fix()
    assert f"LD_LIBRARY_PATH={tmp_path}" in d.fix()


def test_another_missing_library_is_named_as_it_is(tmp_path):
    other = tmp_path / "linked-only"
    other.mkdir()
    (other / "x.c").write_text("int x(void) { return 0; }\n")
    soname = "libhapex-absent-dep.so.3"
    gcc(
        ["-shared", "-fPIC", f"-Wl,-soname,{soname}", "-o", str(other / soname), str(other / "x.c")]
    )
    build_comm_layer(tmp_path / COMM_LAYER, [str(other / soname)])
    d = diagnose(tmp_path, on_path=True)
    assert d.cause is CommCause.DEPENDENCY_MISSING and not d.libusb_missing
    assert d.missing_library == soname
    assert f"provides {soname}" in d.fix()


def test_a_32_bit_comm_layer_is_a_wrong_architecture(tmp_path):
    comm_32bit(tmp_path / COMM_LAYER)
    for on_path in (True, False):
        d = diagnose(tmp_path, on_path=on_path)
        assert d.cause is CommCause.WRONG_ARCHITECTURE, d
        assert d.file_arch == "32-bit i386"
        assert d.host_arch == host_arch().describe() != d.file_arch
        assert "wrong ELF class: ELFCLASS32" in d.loader_message
        assert f"build for {d.host_arch}" in d.fix()


def test_another_machines_build_is_named_although_the_loader_says_no_such_file(tmp_path):
    comm_other_machine(tmp_path / COMM_LAYER)
    d = diagnose(tmp_path, on_path=True)
    assert d.cause is CommCause.WRONG_ARCHITECTURE
    assert d.file_arch == "64-bit aarch64"
    # The loader skipped it silently: its message alone would send the user looking for a file.
    assert "cannot open shared object file" in d.loader_message
    assert "built for 64-bit aarch64" in d.explain()


def test_no_comm_layer_anywhere_is_a_missing_file(tmp_path):
    d = diagnose(tmp_path, on_path=True)
    assert d.cause is CommCause.MISSING_FILE
    assert COMM_LAYER in d.name
    assert f"{COMM_LAYER}: cannot open shared object file" in d.loader_message
    assert str(tmp_path) in d.explain()
    assert "install the complete Kinova Gen2 SDK" in d.fix()


def test_a_file_that_is_not_a_library(tmp_path):
    (tmp_path / COMM_LAYER).write_text("not an ELF file\n" * 20)
    d = diagnose(tmp_path, on_path=False)
    assert d.cause is CommCause.NOT_A_LIBRARY
    assert "invalid ELF header" in d.loader_message


def test_a_comm_layer_beside_the_command_layer_but_off_the_path(tmp_path):
    build_comm_layer(tmp_path / COMM_LAYER)
    d = diagnose(tmp_path, on_path=False)
    assert d.cause is CommCause.NOT_ON_LOADER_PATH
    assert f"LD_LIBRARY_PATH={tmp_path}" in d.fix()
    assert "LD_LIBRARY_PATH=(unset) when this process started" in d.explain()
    # Set after start: the loader ignores it, and the diagnosis says so.
    late = diagnose_comm_layer(
        None,
        tmp_path,
        environ={"LD_LIBRARY_PATH": str(tmp_path)},
        started_with={},
        system_dirs=NO_SYSTEM_DIRS,
    )
    assert late.cause is CommCause.NOT_ON_LOADER_PATH
    assert "changed since, which the loader ignores" in late.explain()


def test_a_comm_layer_that_loads_says_the_failure_is_elsewhere(tmp_path):
    build_comm_layer(tmp_path / COMM_LAYER)
    d = diagnose(tmp_path, on_path=True)
    assert d.cause is CommCause.LOADS
    assert d.path == str(tmp_path / COMM_LAYER)


def test_the_names_come_from_the_command_layer_itself(tmp_path):
    name = "Hapex.Test.CommLayerUbuntu.so"
    command = build_fake_sdk(tmp_path, comm_layer=False, comm_name=name)
    assert comm_layer_names_in(command) == (name,)
    build_comm_layer(tmp_path / COMM_LAYER)  # the usual name is there, but not the one used
    d = diagnose_comm_layer(command, started_with={}, environ={}, system_dirs=NO_SYSTEM_DIRS)
    assert d.cause is CommCause.MISSING_FILE and d.name == name


def test_elf_arch_of_this_process_and_of_non_elf(tmp_path):
    host = host_arch()
    assert host is not None and host.bits == 64
    (tmp_path / "t").write_text("text")
    assert elf_arch(tmp_path / "t") is None
    assert elf_arch(tmp_path / "absent") is None


# -- through the SDK binding -------------------------------------------------------------------
def test_init_api_2002_with_a_comm_layer_missing_libusb(tmp_path):
    sdk = tmp_path / "sdk"
    build_fake_sdk(sdk, comm_links=[str(absent_libusb(tmp_path))])
    result = run_python(
        """
        from drivers.kinova.sdk_errors import SdkCommLayerLibusbMissing
        from drivers.kinova.sdk_loader import load_sdk
        try:
            load_sdk().init_api()
        except SdkCommLayerLibusbMissing as e:
            print(e.diagnosis.cause.value, e.code)
            print(e)
        """,
        {
            "LD_LIBRARY_PATH": str(sdk),
            "HAPEX_KINOVA_SDK_DIR": str(sdk),
            "FAKE_KINOVA_REQUIRE_COMM": "1",
        },
    )
    assert result.returncode == 0, result.stderr
    first, text = result.stdout.split("\n", 1)
    assert first == "dependency_missing 2002"
    assert "InitAPI returned 2002 (comm library not loaded)" in text
    assert f"{ABSENT_LIBUSB}: cannot open shared object file" in text
    assert "apt install libusb-1.0-0" in text


def test_init_api_2002_off_the_path_is_diagnosed_in_process(fake_sdk, monkeypatch):
    monkeypatch.setenv("FAKE_KINOVA_REQUIRE_COMM", "1")
    fake_sdk.reset()
    with pytest.raises(SdkCommLayerMissing) as e:
        load_sdk().init_api()
    assert not isinstance(e.value, LibusbMissing)
    assert e.value.diagnosis is not None
    assert e.value.diagnosis.cause is CommCause.NOT_ON_LOADER_PATH
    assert e.value.diagnosis.path == str(fake_sdk.path.parent / COMM_LAYER)


def test_a_32_bit_command_layer_names_both_architectures(tmp_path):
    comm_32bit(tmp_path / LIBRARY_NAMES[0])
    comm_32bit(tmp_path / COMM_LAYER)
    with pytest.raises(SdkLoadError) as e:
        load_sdk(tmp_path)
    text = str(e.value)
    assert "wrong ELF class: ELFCLASS32" in text
    assert f"built for 32-bit i386, this process runs {host_arch().describe()}" in text
    assert e.value.comm_layer is not None
    assert e.value.comm_layer.cause is CommCause.WRONG_ARCHITECTURE
    assert "The comm layer, too:" in text


def test_doctor_names_libusb_when_the_comm_layer_cannot_load_it(tmp_path):
    sdk = tmp_path / "sdk"
    build_fake_sdk(sdk, comm_links=[str(absent_libusb(tmp_path))])
    profile = tmp_path / "rig.toml"
    profile.write_text('name = "rig"\n[drivers]\narm = "kinova-usb"\n')
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith("FAKE_KINOVA") and k != "LD_LIBRARY_PATH"
    }
    env.update(
        LD_LIBRARY_PATH=str(sdk), HAPEX_KINOVA_SDK_DIR=str(sdk), FAKE_KINOVA_REQUIRE_COMM="1"
    )
    result = subprocess.run(
        [str(PROJECT / ".venv" / "bin" / "hapex"), "doctor", "--profile", str(profile)],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2, result.stdout + result.stderr
    out = result.stdout
    assert (
        "FAIL  Kinova SDK cannot load its comm layer (InitAPI 2002): libusb-1.0 is missing" in out
    )
    assert f"{ABSENT_LIBUSB}: cannot open shared object file" in out
    assert "fix:   install libusb-1.0 (Debian/Ubuntu: sudo apt install libusb-1.0-0)" in out
    assert "Traceback" not in result.stderr
