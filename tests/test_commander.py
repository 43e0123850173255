"""The commander in-process (no sockets): every command answered once, with MAVLink's semantics."""

import math

import numpy as np
import pytest
from mission_patterns import HOME, mission_items
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from auvmission.service.app import build_gains, statustext_chunks
from auvmission.service.commander import AUTO, HOLD, MANUAL, Broadcast, Commander, PersistHome
from auvmission.service.config import load_config
from auvmission.service.executor import Executor, MissionLimits
from auvmission.service.mission.geodesy import geodetic_to_ned
from auvmission.service.protocol import Send, Status
from auvmission.service.telemetry import Telemetry
from auvmission.vehicle_sim import load_preset

R = mav
NAN = math.nan


class Rig:
    def __init__(self, items=()):
        cfg = load_config(None)
        lumped = load_preset().lumped()
        gains, _ = build_gains(cfg, load_preset())
        self.executor = Executor(lumped, gains, cfg["control"]["disturbance_bound"], 7, "bspline",
                                 MissionLimits(turn_radius=6.0), 0.6344)
        self.items = tuple(items)
        self.eta = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        self.shifts = []
        self.tm = Telemetry(cfg["telemetry"])
        self.cmd = Commander(1, 1, self.executor, HOME, lambda: self.items, lambda: self.eta, lambda: 0.0,
                             self.shifts.append, self.tm, 3.6, lambda: [("CTRL_RATE_HZ", 50.0)])

    def send(self, command, *params, kind="COMMAND_LONG", target=(1, 1)):
        p = list(params) + [0.0] * (7 - len(params))
        if kind == "COMMAND_LONG":
            msg = mav.MAVLink_command_long_message(*target, command, 0, *p)
        else:
            msg = mav.MAVLink_command_int_message(*target, 0, command, 0, 0, *p[:4], int(p[4] * 1e7), int(p[5] * 1e7),
                                                  p[6])
        msg._header = mav.MAVLink_header(msg.id, srcSystem=255, srcComponent=190)
        out = self.cmd.command(msg, ("gcs", 1))
        acks = [a.msg for a in out if isinstance(a, Send) and a.msg.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1, out  # exactly one answer per command
        return acks[0].result, out


def texts(out):
    return " ".join(a.text for a in out if isinstance(a, Status))


@pytest.mark.parametrize("command,params", [
    (R.MAV_CMD_DO_SET_MODE, (NAN, NAN)), (R.MAV_CMD_DO_SET_MODE, (math.inf, 3)), (R.MAV_CMD_REQUEST_MESSAGE, (NAN,)),
    (R.MAV_CMD_REQUEST_MESSAGE, (1e30,)), (R.MAV_CMD_GET_HOME_POSITION, (NAN,)),
    (R.MAV_CMD_SET_MESSAGE_INTERVAL, (NAN, 1e6)), (R.MAV_CMD_SET_MESSAGE_INTERVAL, (30, NAN)),
    (R.MAV_CMD_MISSION_START, (NAN, 0)), (R.MAV_CMD_MISSION_START, (-math.inf, 0)),
    (R.MAV_CMD_COMPONENT_ARM_DISARM, (NAN,)), (R.MAV_CMD_DO_CHANGE_SPEED, (1, NAN)),
    (R.MAV_CMD_DO_SET_HOME, (0, 0, 0, 0, NAN, NAN, NAN)),
])
def test_non_finite_parameters_are_refused_with_an_ack(command, params):
    rig = Rig()
    result, out = rig.send(command, *params)
    assert result in (R.MAV_RESULT_DENIED, R.MAV_RESULT_FAILED) and texts(out)
    assert not rig.cmd.armed and rig.cmd.home == HOME


@pytest.mark.parametrize("p1", [NAN, 2.0, -1.0, 0.5])
def test_only_one_arms_and_only_zero_disarms(p1):
    rig = Rig()
    assert rig.send(R.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)[0] == R.MAV_RESULT_ACCEPTED and rig.cmd.armed
    assert rig.send(R.MAV_CMD_COMPONENT_ARM_DISARM, p1)[0] == R.MAV_RESULT_DENIED and rig.cmd.armed


def test_disarm_while_flying_needs_the_force_value():
    rig = Rig(mission_items([(40.0, 0.0, 2.0)]))
    rig.send(R.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    assert rig.send(R.MAV_CMD_MISSION_START, 0, 0)[0] == R.MAV_RESULT_ACCEPTED and rig.cmd.flying
    result, out = rig.send(R.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)
    assert result == R.MAV_RESULT_DENIED and rig.cmd.armed and "21196" in texts(out)
    assert rig.send(R.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 21196.0)[0] == R.MAV_RESULT_ACCEPTED
    assert not rig.cmd.armed and rig.cmd.mode == HOLD


def test_modes_use_ardusub_numbers_that_mavproxy_names():
    names = mavutil.mode_mapping_bynumber(mav.MAV_TYPE_SUBMARINE)
    assert (names[AUTO], names[MANUAL], names[HOLD]) == ("AUTO", "MANUAL", "POSHOLD")
    rig = Rig(mission_items([(40.0, 0.0, 2.0)]))
    flag = R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert rig.send(R.MAV_CMD_DO_SET_MODE, flag, AUTO)[0] == R.MAV_RESULT_DENIED  # disarmed
    rig.send(R.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    assert rig.send(R.MAV_CMD_DO_SET_MODE, flag, AUTO)[0] == R.MAV_RESULT_ACCEPTED and rig.cmd.mode == AUTO
    estimates = rig.executor.state
    assert rig.send(R.MAV_CMD_DO_SET_MODE, flag, AUTO)[0] == R.MAV_RESULT_ACCEPTED
    assert rig.executor.state is estimates  # AUTO again while flying it: a no-op, nothing reset
    assert rig.send(R.MAV_CMD_DO_SET_MODE, flag, MANUAL)[0] == R.MAV_RESULT_ACCEPTED and rig.cmd.mode == MANUAL
    assert rig.cmd.mission_state == R.MISSION_STATE_PAUSED
    assert rig.send(R.MAV_CMD_DO_SET_MODE, flag, 2)[0] == R.MAV_RESULT_DENIED  # ALT_HOLD is not ours


def test_command_for_another_component_is_not_ours_but_component_zero_is():
    rig = Rig()
    assert rig.send(R.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, target=(1, 0))[0] == R.MAV_RESULT_ACCEPTED
    # the service filters target_component before the commander (tests/test_service.py checks it over UDP)


def test_set_message_interval_semantics():
    rig = Rig()
    tm = rig.tm
    assert rig.send(R.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 1e9)[0] == R.MAV_RESULT_DENIED  # HEARTBEAT is not negotiable
    assert rig.send(R.MAV_CMD_SET_MESSAGE_INTERVAL, 0, -1)[0] == R.MAV_RESULT_DENIED
    for bad in (3.4e38, -2.0, 10.0, 1e12):
        assert rig.send(R.MAV_CMD_SET_MESSAGE_INTERVAL, 30, bad)[0] == R.MAV_RESULT_DENIED
    assert tm.rates == tm.defaults
    assert rig.send(R.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 1e6)[0] == R.MAV_RESULT_ACCEPTED  # 1 s
    assert tm.rates["attitude"] == pytest.approx(1.0)
    assert rig.send(R.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 2e5)[0] == R.MAV_RESULT_ACCEPTED
    assert tm.rates["attitude"] == pytest.approx(5.0)
    due = tm.due(100.0)
    assert "attitude" in due and "heartbeat" in due  # a new interval starts at once
    assert rig.send(R.MAV_CMD_SET_MESSAGE_INTERVAL, 30, -1)[0] == R.MAV_RESULT_ACCEPTED
    assert tm.rates["attitude"] == 0.0
    assert rig.send(R.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 0)[0] == R.MAV_RESULT_ACCEPTED
    assert tm.rates["attitude"] == tm.defaults["attitude"]


def test_set_home_moves_the_frame_not_the_vehicle():
    rig = Rig()
    rig.eta = np.array([10.0, 20.0, 3.0, 0.0, 0.0, 0.0])
    new_lat, new_lon = HOME.lat + 0.001, HOME.lon + 0.001
    result, out = rig.send(R.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, new_lat, new_lon, 0.0, kind="COMMAND_INT")
    assert result == R.MAV_RESULT_ACCEPTED and any(isinstance(a, PersistHome) for a in out)
    assert rig.cmd.home.lat == pytest.approx(new_lat, abs=1e-7)
    # the vehicle's position in the new frame: the same place on the earth
    expect = np.array(geodetic_to_ned(rig.cmd.home, *_geo(HOME, rig.eta))) - rig.eta[:3]
    np.testing.assert_allclose(rig.shifts[0], expect, atol=1e-6)
    assert rig.send(R.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 0.0, 0.0, 0.0)[0] == R.MAV_RESULT_DENIED  # 0, 0: refused


def _geo(home, eta):
    from auvmission.service.mission.geodesy import ned_to_geodetic
    return ned_to_geodetic(home, *eta[:3])


def test_change_speed_bounds_and_defaults():
    rig = Rig()
    result, out = rig.send(R.MAV_CMD_DO_CHANGE_SPEED, 1, 9.0)
    assert result == R.MAV_RESULT_DENIED and "3.60 m/s" in texts(out)
    assert rig.send(R.MAV_CMD_DO_CHANGE_SPEED, 1, 1.1)[0] == R.MAV_RESULT_ACCEPTED and rig.executor.speed == 1.1
    assert rig.send(R.MAV_CMD_DO_CHANGE_SPEED, 1, -1)[0] == R.MAV_RESULT_ACCEPTED and rig.executor.speed == 1.1
    assert rig.send(R.MAV_CMD_DO_CHANGE_SPEED, 1, -2)[0] == R.MAV_RESULT_ACCEPTED
    assert rig.executor.speed == rig.executor.default_speed


def test_wrong_home_refuses_the_start_with_the_distance():
    far = mission_items([(68_000.0, 0.0, 5.0)])
    rig = Rig(far)
    rig.send(R.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    result, out = rig.send(R.MAV_CMD_MISSION_START, 0, 0)
    assert result == R.MAV_RESULT_FAILED and "68000 m away" in texts(out) and not rig.cmd.flying


def test_fault_holds_and_mission_state_is_not_active():
    rig = Rig(mission_items([(40.0, 0.0, 2.0)]))
    rig.send(R.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    rig.send(R.MAV_CMD_MISSION_START, 0, 0)
    out = rig.cmd.on_fault("a_1/d_e = 0.01: virtual target not ahead")
    assert rig.cmd.mode == HOLD and rig.cmd.mission_state == R.MISSION_STATE_PAUSED
    mc = next(a.msg for a in out if isinstance(a, Broadcast))
    assert mc.mission_state == R.MISSION_STATE_PAUSED and "holding" in texts(out)


def test_long_statustext_goes_out_in_mavlink2_chunks():
    text = "path re-acquired towards item 117 (2 of 3): a_1/d_e = -0.998: virtual target not ahead"
    parts = statustext_chunks(R.MAV_SEVERITY_WARNING, text, 7)
    assert len(parts) == 2 and all(p.id == 7 for p in parts) and [p.chunk_seq for p in parts] == [0, 1]
    assert b"".join(p.text if isinstance(p.text, bytes) else p.text.encode() for p in parts).decode() == text
    exact = statustext_chunks(6, "x" * 100, 9)
    assert [len(p.text) for p in exact] == [50, 50, 0]  # filled exactly: an empty chunk ends it
    assert statustext_chunks(6, "short", 3)[0].id == 0


def test_params_are_read_only():
    rig = Rig()
    msg = mav.MAVLink_param_set_message(1, 1, b"CTRL_RATE_HZ", 10.0, mav.MAV_PARAM_TYPE_REAL32)
    out = rig.cmd.param(msg, "gcs")
    pv = out[0].msg
    assert pv.param_value == 50.0 and "read-only" in texts(out)


def test_unknown_parameter_gets_an_answer():
    rig = Rig()
    msg = mav.MAVLink_param_request_read_message(1, 1, b"NOPE", -1)
    out = rig.cmd.param(msg, "gcs")
    assert "no parameter 'NOPE'" in texts(out)
    msg = mav.MAVLink_param_request_read_message(1, 1, b"", 99)
    assert "no parameter index 99" in texts(rig.cmd.param(msg, "gcs"))
