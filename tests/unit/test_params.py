"""The parameter table and store (flightcore/params/store.py): declared once, validated, persisted atomically by
the saver (flightcore/io/params_saver.py) off the caller's thread, coalesced, whole after a kill -9."""

import json
import math
import subprocess
import sys
import threading

import pytest

from flightcore.control.controllers import CONTROLLER_NAMES
from flightcore.control.controllers.presets import REALISTIC
from flightcore.io.params_saver import ParamSaver
from flightcore.params.store import BY_NAME, PARAM_ID_LEN, PARAMS, ParamStore, ParamType


def test_every_parameter_is_declared_once_with_a_mavlink_sized_name():
    names = [p.name for p in PARAMS]
    assert len(names) == len(set(names))
    assert all(0 < len(n) <= PARAM_ID_LEN for n in names)
    for required in ("MIS_TAKEOFF_ALT", "MPC_XY_CRUISE", "RTL_RETURN_ALT", "COM_DL_LOSS_T", "NAV_DLL_ACT",
                     "NAV_ACC_RAD", "GF_MAX_HOR_DIST", "FS_CTRL", "NTS_C1_Z", "NTS_C2_YAW", "NTS_P", "NTS_Q",
                     "HGA_EPS_ROLL", "FOS_LAM_Z", "SOS_K2_PITCH", "MC_ROLLRATE_P", "MPC_XY_VEL_P_ACC"):
        assert required in BY_NAME
    assert all(p.description and p.min <= p.default <= p.max for p in PARAMS)


def test_defaults_are_the_realistic_gain_set():
    g = ParamStore().gains()
    assert (g.ntsmc, g.fosmc, g.sosmc, g.hga, g.position) == (REALISTIC.ntsmc, REALISTIC.fosmc, REALISTIC.sosmc,
                                                              REALISTIC.hga, REALISTIC.position)
    assert g.px4pid.mpc_tiltmax_air_rad == pytest.approx(REALISTIC.px4pid.mpc_tiltmax_air_rad)
    assert ParamStore().controller == "ntsmc"


def test_a_set_in_range_applies_and_changes_the_gains():
    s = ParamStore()
    r = s.set("NTS_C1_Z", 3.0)
    assert r.accepted and r.value == 3.0 and s.gains().ntsmc.c1[0] == 3.0
    assert s.set("FS_CTRL", CONTROLLER_NAMES.index("px4pid")).accepted and s.controller == "px4pid"


@pytest.mark.parametrize("name,value,words", [
    ("MIS_TAKEOFF_ALT", 1000.0, "outside [0.5, 100] m"),
    ("MIS_TAKEOFF_ALT", float("nan"), "not finite"),
    ("MIS_TAKEOFF_ALT", "high", "not a number"),
    ("NAV_DLL_ACT", 1.5, "whole numbers"),
    ("NTS_P", 4, "odd"),
    ("NTS_P", 7, "1 < p/q < 2"),
    ("NOPE", 1.0, "unknown parameter"),
])
def test_a_refused_set_keeps_the_old_value_and_says_why(name, value, words):
    s = ParamStore()
    before = dict(s.values)
    r = s.set(name, value)
    assert not r.accepted and words in r.reason
    assert s.values == before
    if name in BY_NAME:
        assert r.value == before[name]  # the answer carries the value still in force
    else:
        assert math.isnan(r.value)


def test_a_value_refused_by_the_gain_check_never_stands_in_the_store():
    """The saver thread snapshots the store at any moment: a value that the gain check then refuses (an even NTSMC
    p) must not be in it even while it is being checked, or it could reach the file."""
    s = ParamStore()
    old = s.get("NTS_P")
    seen = []
    check = s.gains

    def spy(values=None):
        seen.append(s.values["NTS_P"])
        return check(values)

    s.gains = spy
    result = s.set("NTS_P", 4)
    assert not result.accepted and s.get("NTS_P") == old
    assert seen and set(seen) == {old}


def test_int32_parameters_stay_integers():
    s = ParamStore()
    assert BY_NAME["NAV_DLL_ACT"].type is ParamType.INT32
    s.set("NAV_DLL_ACT", 2.0)
    assert s.get("NAV_DLL_ACT") == 2 and isinstance(s.get("NAV_DLL_ACT"), int)


def test_values_persist_and_reload(tmp_path):
    path = tmp_path / "instance0" / "params.json"
    s = ParamStore(path)
    saver = ParamSaver(s)
    assert s.set("RTL_RETURN_ALT", 42.0).accepted
    assert s.set("NTS_C2_ROLL", 0.2).accepted
    assert not s.set("RTL_RETURN_ALT", -5.0).accepted  # a refused set is not written
    assert saver.close()  # a clean stop writes what is unsaved
    again = ParamStore(path)
    assert again.get("RTL_RETURN_ALT") == 42.0 and again.get("NTS_C2_ROLL") == 0.2
    assert again.load_warnings == []
    assert list(path.parent.iterdir()) == [path]  # no temporary file left behind
    stored = json.loads(path.read_text())["values"]
    assert stored == {"NTS_C2_ROLL": 0.2, "RTL_RETURN_ALT": 42.0}  # only what differs from the defaults


def test_a_damaged_file_keeps_defaults_and_reports(tmp_path):
    path = tmp_path / "params.json"
    path.write_text("{ not json")
    s = ParamStore(path)
    assert s.get("MIS_TAKEOFF_ALT") == BY_NAME["MIS_TAKEOFF_ALT"].default
    assert s.load_warnings and "unreadable" in s.load_warnings[0]
    path.write_text(json.dumps({"values": {"MIS_TAKEOFF_ALT": 5000, "MPC_XY_CRUISE": 7.0}}))
    s = ParamStore(path)
    assert s.get("MPC_XY_CRUISE") == 7.0 and s.get("MIS_TAKEOFF_ALT") == BY_NAME["MIS_TAKEOFF_ALT"].default
    assert any("MIS_TAKEOFF_ALT" in w for w in s.load_warnings)


def test_a_set_never_writes_on_the_callers_thread_and_a_burst_is_one_write(tmp_path, monkeypatch):
    path = tmp_path / "params.json"
    s = ParamStore(path)
    writers, wrote = [], threading.Semaphore(0)
    save = ParamStore.save

    def watched_save(self, values=None):
        save(self, values)
        writers.append(threading.current_thread())
        wrote.release()

    monkeypatch.setattr(ParamStore, "save", watched_save)
    saver = ParamSaver(s, delay_s=0.3)
    for i in range(50):  # a ground station setting parameters one after another, as on the loop thread
        assert s.set("MIS_TAKEOFF_ALT", 1.0 + i * 0.1).accepted
    assert threading.current_thread() not in writers
    assert wrote.acquire(timeout=10.0)  # the saver's own thread writes, once the burst is over
    assert writers[0] is saver._thread and saver.writes <= 2  # coalesced (2: the machine stalled mid-burst)
    assert saver.close() and threading.current_thread() not in writers
    assert json.loads(path.read_text())["values"] == {"MIS_TAKEOFF_ALT": pytest.approx(5.9)}
    assert list(path.parent.iterdir()) == [path]  # no temporary file left


def test_a_later_change_is_written_again_and_a_clean_stop_flushes(tmp_path):
    path = tmp_path / "params.json"
    s = ParamStore(path)
    saver = ParamSaver(s, delay_s=60.0)  # its thread would wait a minute: only close() can have written
    s.set("RTL_RETURN_ALT", 12.0)
    assert saver.pending and not path.exists()
    assert saver.flush() and ParamStore(path).get("RTL_RETURN_ALT") == 12.0 and not saver.pending
    s.set("RTL_RETURN_ALT", 13.0)
    assert saver.close() and ParamStore(path).get("RTL_RETURN_ALT") == 13.0 and saver.writes == 2


KILLED_WRITER = """
import sys
from flightcore.io.params_saver import ParamSaver
from flightcore.params.store import ParamStore
s = ParamStore(sys.argv[1])
saver = ParamSaver(s, delay_s=0.0)
print("writing", flush=True)
i = 0
while True:
    i += 1
    s.set("RTL_RETURN_ALT", 2.0 + i % 100)
    saver.flush()
"""


def test_the_file_is_whole_after_a_kill_9_in_the_middle_of_writing(tmp_path):
    path = tmp_path / "params.json"
    for n in range(3):
        proc = subprocess.Popen([sys.executable, "-c", KILLED_WRITER, str(path)], stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline() == "writing\n"
        threading.Event().wait(0.05 + 0.05 * n)  # killed at a moment it is writing, whatever it is doing then
        proc.kill()
        proc.wait()
        proc.stdout.close()
        data = json.loads(path.read_text())  # whole, valid JSON: the last complete write
        assert 2.0 <= data["values"].get("RTL_RETURN_ALT", 30.0) <= 101.0
        store = ParamStore(path)  # what the killed save left behind is removed, and nothing else is said
        assert [w for w in store.load_warnings if "temporary file" not in w] == []
        assert not list(tmp_path.glob(".params-*")), "a killed save's temporary file outlived the next opening"


def test_opening_removes_the_temporary_files_of_killed_saves_and_only_its_own(tmp_path):
    path = tmp_path / "params-0.json"
    ParamStore(path).save()
    own = [tmp_path / f".params-params-0.json.{tag}" for tag in ("a1b2c3d4", "zz_9")]  # a kill -9 before the rename
    legacy = tmp_path / ".params-k3j_x9a0"  # the earlier naming: no file name in it
    other = tmp_path / ".params-params-1.json.q8w7e6r5"  # a fleet's other vehicle, mid-save in the same directory
    for f in (*own, legacy, other):
        f.write_text('{"format": "flightstack-par')
    store = ParamStore(path)
    assert sorted(store.removed_temps) == sorted([*own, legacy])
    assert other.exists(), "the temporary file of another store's save was taken for this one's"
    assert store.load_warnings == [f"removed 3 temporary file(s) of an interrupted save beside {path.name}"]
    assert json.loads(path.read_text())["format"] == "flightstack-params-1"  # the file itself untouched
    store.set("RTL_RETURN_ALT", 12.0)
    store.save()
    assert {f.name for f in tmp_path.iterdir()} == {path.name, other.name}  # a save leaves no temporary file
