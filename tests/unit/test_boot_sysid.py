"""Who assumes sysid = 1 + instance: `up` reads the MAV_SYS_ID a core will boot with from its parameter file, so the
page it starts selects that vehicle (docs/mavlink.md, "Identity and standard parameters")."""

from __future__ import annotations

import json

from flightstack.cli import build_parser
from flightstack.launcher import boot_sysid, build_children


def up_args(*extra):
    return build_parser().parse_args(["up", "--instance", "3", *map(str, extra)])


def test_up_selects_the_vehicle_by_the_mav_sys_id_of_its_parameter_file(tmp_path):
    params = tmp_path / "params.json"
    assert boot_sysid(up_args("--params", params), 0, 3) == 4  # no file yet: 1 + instance
    params.write_text(json.dumps({"format": "flightstack-params-1", "values": {"MAV_SYS_ID": 77}}))
    args = up_args("--params", params)
    assert boot_sysid(args, 0, 3) == 77
    gcs = next(c for c in build_children(args) if c.name == "gcs")
    assert gcs.argv[gcs.argv.index("--select") + 1] == "77"
    for bad in ("{", json.dumps({"values": {"MAV_SYS_ID": 300}}), json.dumps({"values": {"MAV_SYS_ID": "x"}})):
        params.write_text(bad)
        assert boot_sysid(up_args("--params", params), 0, 3) == 4  # the core says what is wrong with it
