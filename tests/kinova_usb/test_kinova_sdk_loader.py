"""Loading the command layer, and the errors that name what is missing."""

from pathlib import Path

import pytest
from fake_kinova_sdk.build import COMM_LAYER, build_fake_sdk, gcc
from fresh_interpreter import run_python

from drivers.errors import DeviceNotFound
from drivers.kinova.sdk_errors import (
    LibusbMissing,
    SdkCallError,
    SdkCommLayerMissing,
    SdkIncompatible,
    SdkLibraryNotFound,
    SdkLoadError,
    SdkNoDevice,
)
from drivers.kinova.sdk_loader import LIBRARY_NAMES, load_sdk

HERE = Path(__file__).resolve().parent
PROJECT = HERE.parents[1]


def test_missing_library_in_sdk_dir_names_the_dir_and_the_variable(tmp_path, monkeypatch):
    monkeypatch.setenv("HAPEX_KINOVA_SDK_DIR", str(tmp_path))
    with pytest.raises(SdkLibraryNotFound) as e:
        load_sdk()
    text = str(e.value)
    assert str(tmp_path) in text
    assert "HAPEX_KINOVA_SDK_DIR" in text
    assert all(name in text for name in LIBRARY_NAMES)
    assert isinstance(e.value, DeviceNotFound)  # a user-fixable error: exit 2 in the CLI


def test_missing_library_on_loader_path_says_where_it_looked(monkeypatch):
    monkeypatch.delenv("HAPEX_KINOVA_SDK_DIR", raising=False)
    names = ("Hapex.Absent.CommandLayer.so", "HapexAbsentToo.so")
    with pytest.raises(SdkLibraryNotFound) as e:
        load_sdk(names=names, environ={"LD_LIBRARY_PATH": "/opt/nothing"})
    text = str(e.value)
    assert "LD_LIBRARY_PATH=/opt/nothing" in text
    assert "HAPEX_KINOVA_SDK_DIR" in text
    assert all(name in text for name in names)


def test_the_second_file_name_is_found_when_the_first_is_absent(tmp_path, fake_sdk):
    build_fake_sdk(tmp_path, name="USBCommandLayerUbuntu.so", comm_layer=False)
    sdk = load_sdk(tmp_path)
    assert sdk.path == tmp_path / "USBCommandLayerUbuntu.so"
    assert sdk.api_version() == (5, 2, 0)


def test_dynamic_loader_finds_the_library_by_file_name(fake_sdk_dir):
    # No HAPEX_KINOVA_SDK_DIR: the bare file name through LD_LIBRARY_PATH, and the fake's
    # InitAPI loads its comm layer by bare name exactly as the real one does.
    result = run_python(
        """
        from drivers.kinova.sdk_loader import load_sdk
        sdk = load_sdk()
        sdk.init_api()
        print(sdk.path)
        """,
        {"LD_LIBRARY_PATH": str(fake_sdk_dir), "FAKE_KINOVA_REQUIRE_COMM": "1"},
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == str(fake_sdk_dir / LIBRARY_NAMES[0])


def test_comm_layer_not_on_ld_library_path_tells_to_set_it_before_start(fake_sdk, monkeypatch):
    # The comm layer sits beside the command layer, but this process started without the
    # directory on LD_LIBRARY_PATH, so the fake's bare-name dlopen fails: InitAPI returns 2002.
    assert (fake_sdk.path.parent / COMM_LAYER).is_file()
    monkeypatch.setenv("FAKE_KINOVA_REQUIRE_COMM", "1")
    fake_sdk.reset()
    sdk = load_sdk()
    with pytest.raises(SdkCommLayerMissing) as e:
        sdk.init_api()
    text = str(e.value)
    assert "InitAPI returned 2002 (comm library not loaded)" in text
    assert f"LD_LIBRARY_PATH={fake_sdk.path.parent}" in text
    assert "before starting the process" in text
    assert (e.value.function, e.value.code) == ("InitAPI", 2002)


def test_libusb_missing_is_named(tmp_path, monkeypatch):
    # A command layer that needs a libusb the loader cannot find: the real dlopen error.
    stub_dir = tmp_path / "stub"
    stub_dir.mkdir()
    soname = "libusb-1.0.so.0.hapex-test-absent"
    (stub_dir / "usb.c").write_text("int libusb_init(void *ctx) { (void)ctx; return 0; }\n")
    gcc(
        [
            "-shared",
            "-fPIC",
            f"-Wl,-soname,{soname}",
            "-o",
            str(stub_dir / soname),
            str(stub_dir / "usb.c"),
        ]
    )
    sdk_dir = tmp_path / "sdk"
    build_fake_sdk(sdk_dir, extra=["-Wl,--no-as-needed", str(stub_dir / soname)], comm_layer=False)
    monkeypatch.setenv("HAPEX_KINOVA_SDK_DIR", str(sdk_dir))
    with pytest.raises(LibusbMissing) as e:
        load_sdk()
    text = str(e.value)
    assert "libusb-1.0" in text
    assert "apt install libusb-1.0-0" in text
    assert soname in text  # the loader's own words are kept


def test_a_file_that_is_not_a_library_gets_the_loader_message(tmp_path):
    (tmp_path / LIBRARY_NAMES[0]).write_text("not an ELF file")
    with pytest.raises(SdkLoadError) as e:
        load_sdk(tmp_path)
    assert str(tmp_path / LIBRARY_NAMES[0]) in str(e.value)


def test_a_library_without_the_sdk_functions_is_refused(tmp_path):
    (tmp_path / "x.c").write_text("int Unrelated(void) { return 0; }\n")
    gcc(["-shared", "-fPIC", "-o", str(tmp_path / LIBRARY_NAMES[0]), str(tmp_path / "x.c")])
    with pytest.raises(SdkIncompatible, match="does not export InitAPI"):
        load_sdk(tmp_path)


def test_no_device_at_init_is_device_not_found(fake_sdk):
    fake_sdk.set_devices()
    with pytest.raises(SdkNoDevice) as e:
        load_sdk().init_api()
    assert "InitAPI returned 1015 (no device found)" in str(e.value)
    assert "powered on" in str(e.value)
    assert isinstance(e.value, DeviceNotFound)


def test_calls_before_init_name_the_function_and_code(fake_sdk):
    sdk = load_sdk()
    with pytest.raises(SdkCallError) as e:
        sdk.start_control_api()
    assert (e.value.function, e.value.code) == ("StartControlAPI", 2101)
    assert "StartControlAPI returned 2101 (API not initialised)" in str(e.value)


@pytest.mark.parametrize(
    "function",
    [
        "EraseAllTrajectories",
        "SetAngularControl",
        "MoveHome",
        "GetAngularPosition",
        "GetCartesianPosition",
    ],
)
def test_any_other_code_raises_naming_function_and_code(fake_sdk, function):
    sdk = load_sdk()
    sdk.init_api()
    fake_sdk.set_result(function, 9999)
    calls = {
        "EraseAllTrajectories": sdk.erase_all_trajectories,
        "SetAngularControl": sdk.set_angular_control,
        "MoveHome": sdk.move_home,
        "GetAngularPosition": sdk.get_angular_position,
        "GetCartesianPosition": sdk.get_cartesian_position,
    }
    with pytest.raises(SdkCallError) as e:
        calls[function]()
    assert str(e.value) == f"Kinova SDK {function} returned 9999 (unknown SDK error 9999)"
    assert not isinstance(e.value, DeviceNotFound)


def test_get_devices_result_code_is_checked(fake_sdk):
    sdk = load_sdk()
    sdk.init_api()
    fake_sdk.set_result("GetDevices", 1234)
    with pytest.raises(SdkCallError, match="GetDevices returned 1234"):
        sdk.get_devices()


def test_c_side_agrees_on_struct_sizes(fake_sdk):
    import ctypes

    from drivers.kinova.sdk_types import KinovaDevice, TrajectoryPoint

    assert fake_sdk.sizeof_trajectory_point() == ctypes.sizeof(TrajectoryPoint) == 120
    assert fake_sdk.sizeof_kinova_device() == ctypes.sizeof(KinovaDevice) == 60
