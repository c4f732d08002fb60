"""The device manager: which sensors and motors are on the brick now, read as labelled values (paper §2.1).

A *port map* (``envs/nxt/paper_robot.yaml``) says which ports exist, which device is planned on each, the
labels to use, and the detection policy; a *catalogue* (``envs/nxt/devices.yaml``) says how each kind of
device is identified, read and decoded and declares its fields' ranges. Every step :meth:`DeviceManager.poll`
returns the raw value of every label present now (the paper's sensation values) and the set of devices,
so that a device appearing, disappearing or changing on a port is a reconfiguration:

- **Digital (I2C) sensors** are identified from their vendor/type registers (one 16-byte read at 0x08),
  at start, every ``identify_every`` steps, and after any read error; between identifications every data
  read also checks presence (a port with no device answers "bus error"). A device of another kind on a
  port is a new device with its own labels.
- **Motors** cannot be detected electrically on the stock firmware; with ``detect: probe`` an absent port is
  pulsed every ``probe_every`` steps (``probe_power`` for at most ``probe_degrees``) and the motor is present
  once the pulse moves its encoder; a present motor that stays still for ``stall_steps`` powered steps is
  taken as unplugged. ``detect: always`` declares it present.
- **Analog sensors** (touch) read about 1023 released, exactly like an empty port: ``detect: first_press``
  (present from the first press), ``declared`` (present from the start) or ``operator`` (present after
  ``attach``). Documented in docs/nxt.md.

**Corruption cannot invent or remove a device.** LCP has no checksum, so every reply is checked for
plausibility before it is believed (:func:`implausible_output_state`, :func:`implausible_input_values`,
identity registers printable ASCII, LSREAD padding all zero, decoded values in their declared range, a
motor's encoder advancing at most what its maximum speed allows); an implausible reply is a read error for
that step. And a device change — a sensor appearing, vanishing or changing kind, a motor found by a probe,
an analog sensor's first press — is believed only after ``confirm_reads`` (N, default 3) consecutive
reads agree; a port whose device is in doubt reports no values meanwhile.

Round trips per step (steady state, the paper's robot): one GETOUTPUTSTATE per present motor, one
GETINPUTVALUES per analog port, one LSREAD per digital sensor (its LSWRITE is sent without reply before
the other reads so the I2C transaction completes meanwhile); motor commands cost none.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from curiotorch.envs.nxt import lcp
from curiotorch.envs.nxt.link import Link
from curiotorch.resources import data_dir

log = logging.getLogger(__name__)

ENVS_DIR = data_dir("envs") / "nxt"
SENSOR_PORTS = {"S1": 0, "S2": 1, "S3": 2, "S4": 3}
MOTOR_PORTS = {"A": 0, "B": 1, "C": 2}
DIRECTIONS = ("forward", "backward", "stop")
ACTIONS_PER_MOTOR = len(DIRECTIONS)
IDENTITY_REGISTER, IDENTITY_LENGTH = 0x08, 16
CONFIRM_READS = 3  # consecutive agreeing reads before a device change is believed (N)
RUN_STATES = (lcp.RUN_IDLE, lcp.RUN_RAMPUP, lcp.RUN_RUNNING, lcp.RUN_RAMPDOWN)
MOTOR_DEFAULTS = {
    "speed_dps": 180.0,
    "max_speed_dps": 1000.0,
    "speed_value": "setting",
    "detect": "probe",
    "probe_power": 30,
    "probe_degrees": 15,
    "probe_min_degrees": 3,
    "stall_steps": 6,
    "strain": False,
}


class PortMapError(ValueError):
    """A port map or catalogue that does not make sense (unknown port, kind, key or decoder)."""


def _s8(b: int) -> int:
    return b - 256 if b > 127 else b


def _decode_u16le(data: bytes) -> list[int]:
    return [data[0] | (data[1] << 8)]


def _decode_u8(data: bytes) -> list[int]:
    return [data[0]]


def _decode_hitechnic_accel(data: bytes) -> list[int]:
    hi = [_s8(b) for b in data[0:3]]
    lo = [b & 0x03 for b in data[3:6]]
    return [h * 4 + low for h, low in zip(hi, lo, strict=True)] + hi


def implausible_output_state(r: lcp.Reply) -> str | None:
    """Why a GETOUTPUTSTATE reply cannot be the firmware's (None when every field is in its range)."""
    if not -100 <= r.power <= 100 or not -100 <= r.turn <= 100:
        return f"power {r.power} / turn {r.turn} outside -100..100"
    if r.mode > (lcp.MOTORON | lcp.BRAKE | lcp.REGULATED) or r.regulation > lcp.REG_SYNC:
        return f"mode 0x{r.mode:02X} / regulation {r.regulation} not a firmware value"
    if r.run_state not in RUN_STATES:
        return f"run state 0x{r.run_state:02X} not a firmware value"
    return None


def implausible_input_values(r: lcp.Reply) -> str | None:
    """Why a GETINPUTVALUES reply cannot be the firmware's (the A/D converter has 10 bits)."""
    if r.raw > 1023 or r.normalized > 1023:
        return f"raw {r.raw} / normalized {r.normalized} above 1023"
    return None


def _printable(b: bytes) -> bool:
    text = b.rstrip(b"\x00")
    return all(0x20 <= c <= 0x7E for c in text) and not text.count(b"\x00")


DECODERS = {"u16le": _decode_u16le, "u8": _decode_u8, "hitechnic_accel": _decode_hitechnic_accel}


def load_yaml(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        alt = ENVS_DIR / path
        alt = alt if alt.is_file() else ENVS_DIR / f"{path}.yaml"
        if not alt.is_file():
            raise FileNotFoundError(f"port map/catalogue {str(path)!r} not found (also looked in {ENVS_DIR})")
        path = alt
    try:
        with open(path, "rb") as f:
            return yaml.safe_load(f) or {}
    except yaml.YAMLError as exc:  # file, line and column on one line
        from curiotorch.yamlerror import describe

        raise PortMapError(describe(exc, path)) from None


def _check_keys(where: str, spec: dict, allowed: set[str]) -> None:
    unknown = set(spec) - allowed
    if unknown:
        raise PortMapError(f"{where}: unknown keys {sorted(unknown)}; allowed: {sorted(allowed)}")


@dataclass
class MotorPort:
    port: int
    name: str
    labels: dict[str, str]
    cfg: dict[str, Any]
    present: bool = False
    direction: str = "stop"
    tacho: int | None = None
    tacho_time: float = 0.0
    stall: int = 0
    probe_start: int | None = None
    action_base: int | None = None
    confirmed: int = 0  # consecutive probes that moved the encoder
    implausible: int = 0  # consecutive encoder readings beyond what the motor can do
    still: tuple[int, float] | None = None  # (tacho, time) when the encoder last moved
    probe_time: float = 0.0  # when the probe's start count was read
    probes: int = 0  # probe pulses sent (a motor with a strain label alternates their direction)

    @property
    def power(self) -> int:
        return round(100 * self.cfg["speed_dps"] / self.cfg["max_speed_dps"])


@dataclass
class SensorPort:
    port: int
    spec: dict[str, Any]
    kind: str  # "i2c" or an analog kind
    present_kind: str | None = None
    identify_due: bool = True
    declared: bool = False
    names: dict[str, str] = field(default_factory=dict)
    candidate: str | None = None  # a kind (or None: nothing) seen instead of present_kind ...
    seen: int = 0  # ... in this many consecutive reads
    mismatches: int = 0  # consecutive analog reads reporting another type/mode than set


@dataclass
class Poll:
    """One step's reading: raw values of the labels present now, and the devices present (by name)."""

    values: dict[str, float]
    devices: list[str]
    round_trips: int = 0


class DeviceManager:
    """Identifies and reads the devices on a brick through a :class:`Link` (see the module docstring)."""

    def __init__(self, link: Link, port_map: dict | str | Path = "paper_robot",
                 catalogue: dict | str | Path = "devices", pending_retries: int = 5,
                 pending_wait_s: float = 0.004, probe_wait_s: float = 0.15,
                 confirm_reads: int = CONFIRM_READS, clock: Callable[[], float] = time.monotonic) -> None:
        if int(confirm_reads) < 1:
            raise PortMapError(f"confirm_reads must be >= 1, not {confirm_reads}")
        self.confirm_reads = int(confirm_reads)
        self.clock = clock  # the robot's time, s (the twin's is simulated): encoder plausibility, stalls
        self.link = link
        self.port_map = load_yaml(port_map) if not isinstance(port_map, dict) else port_map
        self.catalogue = load_yaml(catalogue) if not isinstance(catalogue, dict) else catalogue
        self.pending_retries = pending_retries
        self.pending_wait_s = pending_wait_s
        self.probe_wait_s = probe_wait_s
        pm = self.port_map
        _check_keys("port map", pm, {"name", "slots", "reserve_slots", "action_slots", "identify_every",
                                     "probe_every", "motor_defaults", "motors", "sensors"})
        self.action_slots = pm.get("action_slots", "port_order")
        if self.action_slots not in ("port_order", "appearance"):
            raise PortMapError("action_slots must be 'port_order' or 'appearance'")
        self.identify_every = int(pm.get("identify_every", 10))
        self.probe_every = int(pm.get("probe_every", 20))
        if self.identify_every < 1 or self.probe_every < 1:
            raise PortMapError("identify_every and probe_every must be >= 1")
        self.label_ranges: dict[str, tuple[float, float]] = {}
        self.motors: list[MotorPort] = []
        defaults = dict(MOTOR_DEFAULTS)
        md = pm.get("motor_defaults") or {}
        _check_keys("motor_defaults", md, set(MOTOR_DEFAULTS))
        defaults.update(md)
        for pname, spec in (pm.get("motors") or {}).items():
            if pname not in MOTOR_PORTS:
                raise PortMapError(f"unknown motor port {pname!r}; valid: {sorted(MOTOR_PORTS)}")
            spec = spec or {}
            _check_keys(f"motor {pname}", spec, {"name", "labels", *MOTOR_DEFAULTS})
            n = MOTOR_PORTS[pname] + 1
            cfg = {**defaults, **{k: v for k, v in spec.items() if k in MOTOR_DEFAULTS}}
            if cfg["detect"] not in ("probe", "always"):
                raise PortMapError(f"motor {pname}: detect must be 'probe' or 'always'")
            if cfg["speed_value"] not in ("setting", "measured"):
                raise PortMapError(f"motor {pname}: speed_value must be 'setting' or 'measured'")
            if not isinstance(cfg["strain"], bool):
                raise PortMapError(f"motor {pname}: strain must be true or false, not {cfg['strain']!r}")
            fields = {k: v for k, v in self.catalogue["motor"]["fields"].items() if k != "strain"}
            if cfg["strain"]:  # the strain label (docs/nxt.md "Strain"): the catalogue's motor field
                if not isinstance(self.catalogue["motor"].get("strain"), dict):
                    raise PortMapError(f"motor {pname}: strain: true, but the catalogue has no motor.strain")
                fields["strain"] = self.catalogue["motor"]["strain"]
            labels = self._labels("motor", fields, spec.get("labels"), n)
            m = MotorPort(MOTOR_PORTS[pname], spec.get("name", f"motor{n}"), labels, cfg)
            if not 0 < m.power <= 100:
                raise PortMapError(f"motor {pname}: speed_dps/max_speed_dps gives power {m.power}")
            self.motors.append(m)
        self.sensors: list[SensorPort] = []
        for pname, spec in (pm.get("sensors") or {}).items():
            if pname not in SENSOR_PORTS:
                raise PortMapError(f"unknown sensor port {pname!r}; valid: {sorted(SENSOR_PORTS)}")
            spec = dict(spec or {})
            _check_keys(f"sensor {pname}", spec, {"kind", "expect", "name", "labels", "detect",
                                                   "press_threshold"})
            kind = spec.get("kind", "i2c")
            if kind != "i2c" and kind not in self.catalogue["analog"]:
                raise PortMapError(f"sensor {pname}: unknown kind {kind!r}; valid: "
                                   f"{['i2c', *sorted(self.catalogue['analog'])]}")
            expect = spec.get("expect")
            if expect is not None and expect not in self.catalogue["i2c"]:
                raise PortMapError(f"sensor {pname}: unknown expected device {expect!r}")
            if kind != "i2c" and spec.setdefault("detect", "first_press") not in (
                    "first_press", "declared", "operator"):
                raise PortMapError(f"sensor {pname}: detect must be first_press, declared or operator")
            sp = SensorPort(SENSOR_PORTS[pname], spec, kind)
            sp.declared = kind != "i2c" and spec["detect"] == "declared"
            self.sensors.append(sp)
            planned = expect if kind == "i2c" else kind
            if planned:  # declare the planned labels' ranges up front
                self._device_labels(sp, planned)
        self.appearance: list[str] = []
        self.step_index = 0
        self.read_errors = 0
        self.implausible = 0
        link.on_reconnect.append(self.resume)

    # ---- labels
    def _labels(self, where: str, fields: dict, overrides: dict | None, n: int) -> dict[str, str]:
        overrides = overrides or {}
        unknown = set(overrides) - set(fields)
        if unknown:
            raise PortMapError(f"{where}: unknown label fields {sorted(unknown)}; valid: {sorted(fields)}")
        labels = {}
        for fname, fspec in fields.items():
            label = overrides.get(fname, fspec["label"].format(n=n))
            labels[fname] = label
            lo, hi = fspec["range"]
            self.label_ranges[label] = (float(lo), float(hi))
        return labels

    def _device_labels(self, sp: SensorPort, kind: str) -> dict[str, str]:
        planned = sp.spec.get("expect") if sp.kind == "i2c" else sp.kind
        fields = (self.catalogue["i2c"] if sp.kind == "i2c" else self.catalogue["analog"])[kind]["fields"]
        overrides = sp.spec.get("labels") if kind == planned else None
        return self._labels(f"sensor S{sp.port + 1}", fields, overrides, sp.port + 1)

    def _device_name(self, sp: SensorPort, kind: str) -> str:
        planned = sp.spec.get("expect") if sp.kind == "i2c" else sp.kind
        if kind == planned and "name" in sp.spec:
            return sp.spec["name"]
        return f"{kind}@S{sp.port + 1}"

    # ---- start, reconnect, shutdown
    def initialise(self) -> None:
        """Set every sensor port's type and mode, stop the motors, identify devices and probe motors
        (``confirm_reads`` identifications and probe pulses in a row, so the first step knows them).

        Runs at start and at reset; after a reconnect :meth:`resume` runs instead."""
        for sp in self.sensors:
            if sp.kind == "i2c":
                self.link.send(lcp.set_input_mode(sp.port, lcp.TYPE_LOWSPEED_9V, lcp.MODE_RAW))
                sp.identify_due = True
            else:
                a = self.catalogue["analog"][sp.kind]
                self.link.send(lcp.set_input_mode(sp.port, a["sensor_type"], a["sensor_mode"]))
        for m in self.motors:
            m.direction, m.tacho, m.stall, m.probe_start, m.confirmed = "stop", None, 0, None, 0
            self.link.send(self._motor_telegram(m, "stop"))
        for m in self.motors:
            if m.cfg["detect"] == "always" and not m.present:
                self._motor_appears(m)
        probes = [m for m in self.motors if m.cfg["detect"] == "probe" and not m.present]
        for _ in range(self.confirm_reads):
            started = []
            for m in probes:
                try:
                    m.probe_start = self._output_state(m).tacho_count
                except lcp.LCPError as e:  # LinkDown propagates; a failed read leaves the probe to poll()
                    self._read_error(f"motor {m.name}", e)
                    continue
                self._send_probe(m)
                started.append(m)
            if not started:
                break
            time.sleep(self.probe_wait_s)
            for m in started:
                try:
                    self._check_probe(m, self._output_state(m).tacho_count)
                except lcp.LCPError as e:
                    self._read_error(f"motor {m.name}", e)
            probes = [m for m in probes if not m.present and m.confirmed]
        for _ in range(2 * self.confirm_reads):  # N agreeing reads; a failed read (time-out) is not one
            for sp in self.sensors:
                if sp.kind == "i2c" and (sp.identify_due or sp.seen):
                    self._start_identify(sp)
                    self._identify(sp)

    def resume(self) -> None:
        """After a reconnect: forget encoder baselines (a rebooted brick restarts its counts). Nothing is
        sent: sensor modes are re-set where a read shows them lost (a rebooted brick), devices keep being
        identified and probed on their schedule, so a link that only dropped costs no sensor its validity
        delay, no step a probe's wait and no extra telegram for the next fault to hit."""
        for m in self.motors:
            m.tacho, m.probe_start, m.still = None, None, None

    def _output_state(self, m: MotorPort) -> lcp.Reply:
        """GETOUTPUTSTATE of ``m``'s port, checked for plausibility (:class:`lcp.ProtocolError` if not)."""
        r = self.link.request(lcp.get_output_state(m.port))
        why = implausible_output_state(r)
        if why is not None:
            self.implausible += 1
            raise lcp.ProtocolError(f"implausible GETOUTPUTSTATE reply: {why}")
        return r

    def stop_motors(self, confirm: bool = True) -> None:
        """Stop every output port: brake, then float. With ``confirm`` both commands wait for the brick's
        reply and every port's state is read back; raises (:class:`lcp.LCPError`, ``LinkDown``) unless the
        brick reports each of A, B and C at power 0 and idle. Without, nothing waits (an emergency stop)."""
        for m in self.motors:
            m.direction = "stop"
        brake = lcp.set_output_state(lcp.OUT_ALL, 0, lcp.MOTORON | lcp.BRAKE, lcp.REG_IDLE, 0,
                                     lcp.RUN_RUNNING, 0, reply=confirm)
        coast = lcp.set_output_state(lcp.OUT_ALL, 0, 0, lcp.REG_IDLE, 0, lcp.RUN_IDLE, 0, reply=confirm)
        if not confirm:
            self.link.send(brake)
            self.link.send(coast)
            return
        self.link.request(brake)
        self.link.request(coast)
        for port in range(len(MOTOR_PORTS)):
            r = self.link.request(lcp.get_output_state(port))
            if r.power != 0 or r.run_state != lcp.RUN_IDLE:
                raise lcp.LCPError(f"port {'ABC'[port]} reports power {r.power}, run state "
                                   f"0x{r.run_state:02X} after the stop")

    # ---- motors
    def _motor_telegram(self, m: MotorPort, direction: str) -> bytes:
        power = {"forward": m.power, "backward": -m.power, "stop": 0}[direction]
        return lcp.set_output_state(m.port, power, lcp.MOTORON | lcp.BRAKE | lcp.REGULATED, lcp.REG_SPEED, 0,
                                    lcp.RUN_RUNNING, 0)

    @staticmethod
    def _pulse_s(m: MotorPort) -> float:
        """How long a probe pulse takes to turn a free motor its ``probe_degrees``."""
        c = m.cfg
        return c["probe_degrees"] / (abs(c["probe_power"]) / 100 * c["max_speed_dps"])

    def _send_probe(self, m: MotorPort) -> None:
        m.probe_time = self.clock()
        c = m.cfg
        mode = lcp.MOTORON | lcp.BRAKE | lcp.REGULATED
        power = int(c["probe_power"])
        if c["strain"]:  # a motor that can strain may sit against a stop: probe both ways in turn
            m.probes += 1
            power = power if m.probes % 2 else -power
        self.link.send(lcp.set_output_state(m.port, power, mode, lcp.REG_SPEED, 0,
                                            lcp.RUN_RUNNING, int(c["probe_degrees"])))

    def _check_probe(self, m: MotorPort, tacho: int) -> None:
        """A probe moved the encoder by at least ``probe_min_degrees`` and not beyond its tacho limit (a
        larger jump is a corrupted count, not a motor); ``confirm_reads`` moves in a row make it present."""
        c = m.cfg
        delta = None if m.probe_start is None else abs(tacho - m.probe_start)
        now = self.clock()
        limit = max(c["probe_degrees"] + max(10, c["probe_degrees"]),  # the tacho limit, overshoot ...
                    1.25 * c["max_speed_dps"] * max(0.0, now - m.probe_time) + 20)  # ... or full speed
        m.probe_start = None
        m.tacho, m.tacho_time = tacho, now
        self.link.send(lcp.set_output_state(m.port, 0, 0, lcp.REG_IDLE, 0, lcp.RUN_IDLE, 0))
        if delta is None:
            return
        if delta > limit:
            self.implausible += 1
            self._read_error(f"probe of {m.name}", ValueError(f"encoder jumped {delta} degrees"))
            return
        m.confirmed = m.confirmed + 1 if delta >= c["probe_min_degrees"] else 0
        if m.confirmed >= self.confirm_reads:
            m.confirmed = 0
            self._motor_appears(m)

    def _motor_appears(self, m: MotorPort) -> None:
        m.present, m.stall, m.direction = True, 0, "stop"
        if m.action_base is None:
            if self.action_slots == "port_order":  # A1-A3 the port map's first motor, A4-A6 the second...
                m.action_base = ACTIONS_PER_MOTOR * self.motors.index(m)
            else:
                used = [x.action_base for x in self.motors if x.action_base is not None]
                m.action_base = (max(used) + ACTIONS_PER_MOTOR) if used else 0
        self._note(m.name)
        log.info("NXT motor %s (port %s) present", m.name, "ABC"[m.port])

    @property
    def action_capacity(self) -> int:
        return ACTIONS_PER_MOTOR * len(MOTOR_PORTS)

    def action_table(self) -> list[tuple[str, str] | None]:
        """Per action slot: (motor name, direction) once assigned, else None."""
        table: list[tuple[str, str] | None] = [None] * self.action_capacity
        for m in self.motors:
            if m.action_base is not None:
                for i, d in enumerate(DIRECTIONS):
                    table[m.action_base + i] = (m.name, d)
        return table

    def available_actions(self) -> list[bool]:
        mask = [False] * self.action_capacity
        for m in self.motors:
            if m.present and m.action_base is not None:
                for i in range(ACTIONS_PER_MOTOR):
                    mask[m.action_base + i] = True
        return mask

    def execute(self, action: int) -> None:
        """Send the motor command of action slot ``action`` (no reply: no round trip)."""
        for m in self.motors:
            if m.present and m.action_base is not None and m.action_base <= action < m.action_base + 3:
                direction = DIRECTIONS[action - m.action_base]
                self.link.send(self._motor_telegram(m, direction))
                if direction != m.direction:
                    m.stall = 0
                m.direction = direction
                return
        raise ValueError(f"action slot {action} is not available now")

    # ---- analog and operator-declared devices
    def attach(self, module: str) -> None:
        """Declare an analog sensor (``name`` or kind from the port map) with ``detect: operator`` present."""
        self._operator(module, True)

    def detach(self, module: str) -> None:
        self._operator(module, False)

    def _operator(self, module: str, present: bool) -> None:
        for sp in self.sensors:
            if sp.kind != "i2c" and module in (sp.spec.get("name"), sp.kind, f"S{sp.port + 1}"):
                if sp.spec["detect"] != "operator":
                    raise ValueError(f"{module!r} on S{sp.port + 1} has detect: {sp.spec['detect']}; only "
                                     "'operator' sensors are attached/detached by hand (others are detected)")
                sp.declared = present
                return
        raise ValueError(f"no operator-declared analog sensor {module!r} in the port map; digital sensors "
                         "and motors are detected, not attached by hand")

    # ---- polling
    def poll(self) -> Poll:
        """Read every device once (see the module docstring for the round trips); raises LinkDown."""
        rt0 = self.link.stats.round_trips
        k = self.step_index
        self.step_index += 1
        values: dict[str, float] = {}
        now = self.clock()
        # phase 1: start the I2C transactions (no reply). A present device reads its data; its periodic
        # identity check is started after that read (phase 3), so neither waits on a pending transaction.
        periodic = k % self.identify_every == 0
        plans: dict[int, str] = {}
        for sp in self.sensors:
            if sp.kind != "i2c":
                continue
            if sp.identify_due or (periodic and sp.present_kind is None):
                plans[sp.port] = "identify"
                self._start_identify(sp)
            elif sp.present_kind is not None:
                plans[sp.port] = "data+identify" if periodic else "data"
                self._start_read(sp)
        # phase 2: motors and analog sensors
        for m in self.motors:
            probing = m.probe_start is not None
            if probing and now - m.probe_time < self._pulse_s(m):
                continue  # the pulse is still running (a fast, unpaced step): look at the next step
            probe_due = (not m.present and m.cfg["detect"] == "probe" and not probing
                         and (k % self.probe_every == 0 or m.confirmed > 0))
            if not (m.present or probing or probe_due):
                continue
            try:
                state = self._output_state(m)
            except lcp.LCPError as e:
                self._read_error(f"motor {m.name}", e)
                continue
            tacho = state.tacho_count
            if probing:
                self._check_probe(m, tacho)
                if m.present:  # found by this probe: its labels appear with its actions, this step
                    self._motor_values(m, tacho, now, values)
            elif probe_due:
                m.probe_start = tacho
                self._send_probe(m)
            else:
                self._motor_values(m, tacho, now, values)
        for sp in self.sensors:
            if sp.kind != "i2c":
                self._analog(sp, values)
        # phase 3: finish the I2C transactions
        checks: list[tuple[SensorPort, dict[str, float]]] = []
        fresh: list[SensorPort] = []
        for sp in self.sensors:
            plan = plans.get(sp.port)
            if plan == "identify":
                self._identify(sp)
                if sp.present_kind is not None:  # new (or re-identified) device: read it this step too
                    self._start_read(sp)
                    fresh.append(sp)
            elif plan is not None and sp.present_kind is not None:
                got = self._finish_read(sp, values)
                if plan == "data+identify" and sp.present_kind is not None:
                    self._start_identify(sp)
                    checks.append((sp, got))
        for sp, got in checks:
            kind = sp.present_kind
            self._identify(sp)
            if sp.present_kind != kind or sp.seen:  # swapped (or in doubt) since the data read: that
                # reading belongs to neither
                for label in got:
                    values.pop(label, None)
        for sp in fresh:
            if sp.present_kind is not None:
                self._finish_read(sp, values)
        devices = [n for n in self.appearance if n in self._present_names()]
        return Poll(values, devices, self.link.stats.round_trips - rt0)

    def _present_names(self) -> set[str]:
        names = {m.name for m in self.motors if m.present}
        for sp in self.sensors:
            if sp.present_kind is not None:
                names.add(self._device_name(sp, sp.present_kind))
        return names

    def _note(self, name: str) -> None:
        if name not in self.appearance:
            self.appearance.append(name)

    def _read_error(self, what: str, e: Exception) -> None:
        self.read_errors += 1
        log.info("NXT read of %s failed this step: %s", what, e)

    def _motor_values(self, m: MotorPort, tacho: int, now: float, values: dict[str, float]) -> None:
        delta = 0 if m.tacho is None else tacho - m.tacho
        dt = now - m.tacho_time
        known = m.tacho is not None
        if known and abs(delta) > 1.25 * m.cfg["max_speed_dps"] * max(dt, 0.0) + 20:
            m.implausible += 1  # a corrupted count; N in a row: the counts restarted (a rebooted brick)
            self.implausible += 1
            if m.implausible < self.confirm_reads:
                jump = ValueError(f"encoder jumped {delta} degrees in {dt:.3f} s")
                self._read_error(f"motor {m.name}", jump)
                return
            known, delta = False, 0
        m.implausible = 0
        m.tacho, m.tacho_time = tacho, now
        if m.direction == "stop" or not known or m.still is None or abs(tacho - m.still[0]) >= 1:
            m.still = (tacho, now)  # the encoder moved (or need not have): a new still-stand starts here
        still_s = now - m.still[1]
        stalled = False
        if m.direction != "stop" and known and abs(delta) < 1:
            # a powered step without motion counts once the motor should have turned 2 degrees since it
            # last moved (at a fast, unpaced step rate one step's travel is below the encoder's degree)
            if m.cfg["speed_dps"] * still_s >= 2.0:
                m.stall += 1
                stalled = True
            # a motor with a strain label may stall against a stop: that is strain, not an unplugged motor
            if m.cfg["detect"] == "probe" and m.stall >= m.cfg["stall_steps"] and "strain" not in m.labels:
                log.warning("NXT motor %s: encoder still for %d powered steps: taken as unplugged", m.name,
                            m.stall)
                m.present, m.direction = False, "stop"
                self.link.send(lcp.set_output_state(m.port, 0, 0, lcp.REG_IDLE, 0, lcp.RUN_IDLE, 0))
                return
        else:
            m.stall = 0
        self._note(m.name)
        if m.cfg["speed_value"] == "setting":
            speed = float(m.cfg["speed_dps"])
        else:
            speed = abs(delta) / dt if known and dt > 0 else 0.0
        values[m.labels["speed"]] = speed
        values[m.labels["moving"]] = 1.0 if abs(delta) >= 1 else 0.0
        if "strain" in m.labels:  # stalled: pushing with its stall torque (docs/nxt.md "Strain")
            values[m.labels["strain"]] = 100.0 if stalled else 0.0

    def _analog(self, sp: SensorPort, values: dict[str, float]) -> None:
        detect = sp.spec["detect"]
        if detect == "operator" and not sp.declared:
            sp.present_kind = None
            return
        try:
            r = self.link.request(lcp.get_input_values(sp.port))
        except lcp.LCPError as e:
            self._read_error(f"S{sp.port + 1}", e)
            return
        why = implausible_input_values(r)
        if why is not None:
            self.implausible += 1
            self._read_error(f"S{sp.port + 1}", ValueError(why))
            return
        a = self.catalogue["analog"][sp.kind]
        if r.sensor_type != a["sensor_type"] or r.sensor_mode != a["sensor_mode"]:
            sp.mismatches += 1
            if sp.mismatches >= self.confirm_reads:  # lost (e.g. the brick rebooted), not a corrupted byte
                log.warning("S%d reports type 0x%02X mode 0x%02X: setting it again", sp.port + 1,
                            r.sensor_type, r.sensor_mode)
                self.link.send(lcp.set_input_mode(sp.port, a["sensor_type"], a["sensor_mode"]))
                sp.mismatches = 0
            return
        sp.mismatches = 0
        if not r.valid:
            return
        if detect == "first_press" and not sp.declared:
            pressed = r.raw < sp.spec.get("press_threshold", 600)
            sp.seen = sp.seen + 1 if pressed else 0
            if sp.seen >= self.confirm_reads:
                sp.declared, sp.seen = True, 0
        if not sp.declared:
            return
        if sp.present_kind is None:
            sp.present_kind = sp.kind
            sp.names = self._device_labels(sp, sp.kind)
        self._note(self._device_name(sp, sp.kind))
        values[sp.names["raw"]] = float(r.raw)

    def _ls_request(self, sp: SensorPort) -> lcp.Reply:
        for _ in range(self.pending_retries):
            try:
                return self.link.request(lcp.ls_read(sp.port))
            except lcp.PendingError:
                time.sleep(self.pending_wait_s)
        return self.link.request(lcp.ls_read(sp.port))

    def _identify(self, sp: SensorPort) -> None:
        sp.identify_due = False
        try:
            r = self._ls_request(sp)
        except lcp.BusError:
            self._observe(sp, None)  # nothing acknowledges on this port
            return
        except lcp.ChannelNotReadyError:
            self.link.send(lcp.set_input_mode(sp.port, lcp.TYPE_LOWSPEED_9V, lcp.MODE_RAW))
            sp.identify_due = True
            return
        except lcp.LCPError as e:
            self._read_error(f"identity of S{sp.port + 1}", e)
            sp.identify_due = True
            return
        why = None
        if r.bytes_read != IDENTITY_LENGTH:
            why = f"{r.bytes_read} bytes"
        elif any(r.padding) or not (_printable(r.data[:8]) and _printable(r.data[8:16])):
            why = f"not a firmware identity: {r.data.hex(' ')}"
        if why is not None:
            self.implausible += 1
            self._read_error(f"identity of S{sp.port + 1}", ValueError(why))
            sp.identify_due = True
            return
        vendor = r.data[:8].rstrip(b"\x00 ").decode("ascii")
        dtype = r.data[8:16].rstrip(b"\x00 ").decode("ascii")
        kind = None
        for name, spec in self.catalogue["i2c"].items():
            if spec["vendor"].rstrip() == vendor and spec["type"].rstrip() == dtype:
                kind = name
                break
        if kind is None and self._observe(sp, None, quiet=True):
            log.warning("S%d: unknown digital sensor vendor=%r type=%r (ignored)", sp.port + 1, vendor, dtype)
        elif kind is not None:
            self._observe(sp, kind)

    def _observe(self, sp: SensorPort, kind: str | None, quiet: bool = False) -> bool:
        """One read saw ``kind`` (None: no known device) on ``sp``: a change of ``present_kind`` is believed
        after ``confirm_reads`` agreeing reads in a row (True when this read made it). Meanwhile the port
        is identified again every step."""
        if kind == sp.present_kind:
            sp.seen = 0
            return False
        if sp.seen and sp.candidate == kind:
            sp.seen += 1
        else:
            sp.candidate, sp.seen = kind, 1
        if sp.seen < self.confirm_reads:
            sp.identify_due = True
            return False
        sp.seen = 0
        if sp.present_kind is not None:
            log.warning("S%d: %s gone", sp.port + 1, self._device_name(sp, sp.present_kind))
        sp.present_kind = kind
        if kind is not None:
            sp.names = self._device_labels(sp, kind)
            self._note(self._device_name(sp, kind))
            log.warning("S%d: %s identified", sp.port + 1, self._device_name(sp, kind))
        elif not quiet:
            sp.identify_due = True
        return True

    def _start_identify(self, sp: SensorPort) -> None:
        self.link.send(lcp.ls_write(sp.port, bytes([lcp.I2C_ADDRESS, IDENTITY_REGISTER]), IDENTITY_LENGTH))

    def _start_read(self, sp: SensorPort) -> None:
        rd = self.catalogue["i2c"][sp.present_kind]["read"]
        self.link.send(lcp.ls_write(sp.port, bytes([lcp.I2C_ADDRESS, rd["register"]]), rd["length"]))

    def _finish_read(self, sp: SensorPort, values: dict[str, float]) -> dict[str, float]:
        spec = self.catalogue["i2c"][sp.present_kind]
        try:
            r = self._ls_request(sp)
        except lcp.BusError:
            if self._observe(sp, None):
                return {}
            log.info("S%d: no acknowledgement (%d of %d reads before it is taken as gone)", sp.port + 1,
                     sp.seen, self.confirm_reads)
            return {}
        except lcp.ChannelNotReadyError:
            self.link.send(lcp.set_input_mode(sp.port, lcp.TYPE_LOWSPEED_9V, lcp.MODE_RAW))
            sp.identify_due = True
            return {}
        except lcp.LCPError as e:
            self._read_error(f"S{sp.port + 1}", e)
            sp.identify_due = True
            return {}
        if r.bytes_read != spec["read"]["length"] or any(r.padding):
            self.implausible += 1
            self._read_error(f"S{sp.port + 1}", ValueError(f"{r.bytes_read} bytes read, padding "
                                                           f"{r.padding.hex(' ')}"))
            sp.identify_due = True
            return {}
        if sp.seen:
            if sp.candidate is None:
                sp.seen = 0  # it answered: not gone
            else:
                return {}  # another kind may be on the port: this reading belongs to neither
        decoded = DECODERS[spec["decode"]](r.data)
        fields = spec["fields"]
        out = {}
        for (fname, fspec), v in zip(fields.items(), decoded, strict=True):
            lo, hi = fspec["range"]
            if not lo <= v <= hi:  # e.g. a heading of 400: a corrupted byte, not a measurement
                self.implausible += 1
                self._read_error(f"S{sp.port + 1} {fname}", ValueError(f"{v} outside [{lo}, {hi}]"))
                return {}
            out[sp.names[fname]] = float(v)
        self._note(self._device_name(sp, sp.present_kind))
        values.update(out)
        return out
