"""Random and malformed frames on the TCU's UDS request IDs (physical 0x7E1, functional 0x7DF)
interleaved with valid plant frames: a ``TcuNode`` (uds=True, can-isotp ``CycleUdsLink``) on a
python-can ``virtual`` bus, its cycle called directly with increasing t (property-based,
hypothesis). The node never raises and keeps cycling, its roller commands stay in range, no
calibration value changes without a security unlock (the correct key is never sent), and
what it sends on 0x7E9 is well-formed ISO-TP carrying well-formed UDS responses."""

import itertools
import os

import can
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tcu.config import load_config
from tcu.diagnostics.uds_endpoint import (
    FUNCTIONAL_REQUEST_ID,
    PHYSICAL_REQUEST_ID,
    PHYSICAL_RESPONSE_ID,
)
from tcu.network.frame_codec import FrameCodec
from tcu.realtime.tcu_node import TcuNode

CODEC = FrameCodec()
CFG = load_config()
ROLLER_MAX = CFG["clutch"]["roller_max_mm"]
PERIOD = CFG["tcu"]["cycle_ms"] / 1000.0
UDS_IDS = (PHYSICAL_REQUEST_ID, FUNCTIONAL_REQUEST_ID)
_ids = itertools.count()

# A car at standstill, engine idling, selector in P: every plant message valid.
PLANT_VALUES = {
    "ENGINE_STATUS": {
        "EngineStalled": 0,
        "TorqueInterventionActive": 0,
        "EngineSpeed": 800.0,
        "EngineTorqueActual": 10.0,
        "AccelPedalPos": 0.0,
    },
    "TRANS_SPEEDS": {"InputShaft1Speed": 0.0, "InputShaft2Speed": 0.0, "OutputSpeed": 0.0},
    "WHEEL_SPEEDS": {"BrakeSwitch": 1, "VehicleSpeed": 0.0, "LongAccel": 0.0, "BrakePedal": 30.0},
    "CLUTCH_GEAR_STATUS": {
        "OddGearEngaged": 0,
        "EvenGearEngaged": 0,
        "OddSyncBusy": 0,
        "EvenSyncBusy": 0,
        "Cl1ActuatorFault": 0,
        "Cl2ActuatorFault": 0,
        "Cl1RollerPos": 0.0,
        "Cl2RollerPos": 0.0,
    },
    "DRIVER_CONTROLS": {"SelectorLever": 0, "TipUpCount": 0, "TipDownCount": 0, "Kickdown": 0},
}

byte = st.integers(0, 255)
did = st.one_of(st.sampled_from([0xFE00, 0xFE01, 0xFE02, 0xF195, 0xF400]), st.integers(0, 0xFFFF))
key_any = st.binary(max_size=6)
uds_payload = st.one_of(
    st.binary(min_size=0, max_size=12),  # random service IDs and lengths (truncated too)
    st.tuples(st.just(0x10), byte).map(bytes),  # session control, random sub-function
    st.just(b"\x10\x03"),  # extended session (where a write could be allowed)
    st.tuples(
        st.just(0x27), st.sampled_from([1, 2, 3]), st.binary(min_size=4, max_size=4) | key_any
    ).map(lambda x: bytes(x[:2]) + x[2]),  # security access: random (wrong) keys, truncated
    st.tuples(did, st.binary(min_size=2, max_size=2) | st.binary(max_size=6)).map(
        lambda x: b"\x2e" + x[0].to_bytes(2, "big") + x[1]
    ),  # WriteDataByIdentifier to random DIDs, random data, any length
    st.tuples(did, st.binary(max_size=2)).map(lambda x: b"\x22" + x[0].to_bytes(2, "big") + x[1]),
    st.tuples(st.just(0x19), byte, st.binary(max_size=4)).map(lambda x: bytes(x[:2]) + x[2]),
    st.sampled_from([b"\x3e\x00", b"\x3e\x80", b"\x14\xff\xff\xff", b"\x11\x01", b"\x11\x03"]),
)


def _pad(data: bytes, pad: bool) -> bytes:
    return (data + b"\xcc" * 8)[:8] if pad else data[:8]


# One diagnostic CAN frame: raw garbage, or an ISO-TP frame with random PCI fields.
single = st.tuples(uds_payload, st.booleans()).map(
    lambda x: _pad(bytes([min(len(x[0]), 7)]) + x[0][:7], x[1])
)
single_bad_len = st.tuples(st.integers(0, 15), st.binary(max_size=7)).map(
    lambda x: bytes([x[0]]) + x[1]
)
first = st.tuples(st.integers(0, 0xFFF), st.binary(min_size=0, max_size=6)).map(
    lambda x: bytes([0x10 | x[0] >> 8, x[0] & 0xFF]) + x[1]
)
consecutive = st.tuples(st.integers(0, 15), st.binary(max_size=7)).map(
    lambda x: bytes([0x20 | x[0]]) + x[1]
)
flow_control = st.tuples(st.integers(0, 15), byte, byte, st.booleans()).map(
    lambda x: _pad(bytes([0x30 | x[0], x[1], x[2]]), x[3])
)
diag_frame = st.tuples(
    st.sampled_from(UDS_IDS),
    st.one_of(st.binary(max_size=8), single, single_bad_len, first, consecutive, flow_control),
)


@st.composite
def multi_frame_request(draw):
    """A well-formed (or truncated) multi-frame request: FF, then CFs (maybe cut short)."""
    payload = draw(uds_payload) + draw(st.binary(min_size=7, max_size=40))  # SID + more bytes
    frames = [bytes([0x10 | len(payload) >> 8, len(payload) & 0xFF]) + payload[:6]]
    rest, seq = payload[6:], 1
    while rest:
        frames.append(_pad(bytes([0x20 | seq]) + rest[:7], True))
        rest, seq = rest[7:], (seq + 1) & 0xF
    frames = frames[: draw(st.integers(1, len(frames)))]
    return [(PHYSICAL_REQUEST_ID, f) for f in frames]


cycle = st.fixed_dictionaries(
    {
        "diag": st.one_of(st.lists(diag_frame, max_size=4), multi_frame_request()),
        "plant": st.booleans() | st.just(True),  # mostly the plant frames arrive
    }
)


class IsoTpChecker:
    """Reassembles what the node sends on 0x7E9 and checks every frame's PCI."""

    def __init__(self) -> None:
        self.messages: list[bytes] = []
        self._rx: bytearray | None = None
        self._len = 0
        self._seq = 0

    def frame(self, data: bytes) -> None:
        assert len(data) == 8, data.hex()  # tx_data_min_length 8, padded
        kind = data[0] >> 4
        assert kind in (0, 1, 2, 3), data.hex()
        if kind == 0:
            n = data[0] & 0xF
            assert 1 <= n <= 7, data.hex()
            self._done(bytes(data[1 : 1 + n]))
            self._rx = None
        elif kind == 1:
            n = (data[0] & 0xF) << 8 | data[1]
            assert 8 <= n <= 4095, data.hex()
            self._rx, self._len, self._seq = bytearray(data[2:8]), n, 1
        elif kind == 2:
            assert self._rx is not None, f"consecutive frame without a first frame: {data.hex()}"
            assert data[0] & 0xF == self._seq, data.hex()
            self._seq = (self._seq + 1) & 0xF
            self._rx += data[1:8]
            if len(self._rx) >= self._len:
                self._done(bytes(self._rx[: self._len]))
                self._rx = None
        else:  # flow control for a request the tester sent
            assert data[0] & 0xF in (0, 1, 2), data.hex()

    def _done(self, msg: bytes) -> None:
        if msg[0] == 0x7F:
            assert len(msg) == 3, msg.hex()  # negative response: 7F SID NRC
        else:
            assert msg[0] & 0x40, msg.hex()  # positive response: SID + 0x40
        self.messages.append(msg)


def _plant_frames(counters: dict) -> list[tuple[int, bytes]]:
    out = []
    for name, values in PLANT_VALUES.items():
        counters[name] = (counters.get(name, 0) + 1) & 0xF
        mc = CODEC[name]
        out.append((mc.frame_id, mc.encode(values, counters[name])))
    return out


def _calibration(node) -> tuple:
    up = node.controller.cal.upshift
    return (up.pid_kp, up.pid_ki, up.pid_kd)


# The tester's own start, in extended session: a seed, a random (wrong) key, then a write of
# a random value to a calibration DID, before the random frames.
start = st.none() | st.tuples(
    st.binary(min_size=4, max_size=4),
    st.sampled_from([0xFE00, 0xFE01, 0xFE02]),
    st.binary(min_size=2, max_size=2),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(start, st.lists(cycle, min_size=3, max_size=30))
def test_random_uds_frames_never_crash_unlock_or_malform(extended, seq):
    channel = f"fuzz-uds-{os.getpid()}-{next(_ids)}"
    node_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    tester = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    try:
        node = TcuNode(CFG, node_bus, uds=True, report=lambda _text: None)
        before = _calibration(node)
        counters: dict = {}
        check = IsoTpChecker()
        t = 0.0

        def step(frames):
            nonlocal t
            for fid, data in frames:
                tester.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
            node._cycle(t)
            t += PERIOD
            out = node.out
            assert 0.0 <= out.cl1_roller_cmd_mm <= ROLLER_MAX
            assert 0.0 <= out.cl2_roller_cmd_mm <= ROLLER_MAX
            while (msg := tester.recv(0.0)) is not None:
                if msg.arbitration_id == PHYSICAL_RESPONSE_ID:
                    check.frame(bytes(msg.data))

        if extended is not None:
            # Extended session and a seed, so that the keys and writes that follow are judged
            # where a write could be allowed; a wrong key, then a write all the same.
            key, cal_did, value = extended
            for request in (
                b"\x10\x03",
                b"\x27\x01",
                b"\x27\x02" + key,
                b"\x2e" + cal_did.to_bytes(2, "big") + value,
            ):
                frame = _pad(bytes([len(request)]) + request, True)
                step(_plant_frames(counters) + [(PHYSICAL_REQUEST_ID, frame)])
        for c in seq:
            step((_plant_frames(counters) if c["plant"] else []) + c["diag"])
            assert _calibration(node) == before
            assert node._cal_written == {}
        # Still serving: TesterPresent, and flow control (continue to send) every cycle for
        # the answers to the random requests still queued before its answer (one at a time).
        served = len(check.messages)
        flow = (PHYSICAL_REQUEST_ID, _pad(b"\x30\x00\x00", True))
        step(_plant_frames(counters) + [flow])
        step(_plant_frames(counters) + [(PHYSICAL_REQUEST_ID, _pad(b"\x02\x3e\x00", True))])
        for _ in range(8):
            step(_plant_frames(counters) + [flow])
        assert b"\x7e\x00" in check.messages[served:], check.messages[served:]
        assert _calibration(node) == before
    finally:
        node_bus.shutdown()
        tester.shutdown()
