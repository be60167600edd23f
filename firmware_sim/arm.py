"""The emulated arm: two joint drives on one bus around one SCARA plant.

On each SYNC every drive latches its torque and reports the state sampled at that SYNC; the
plant then runs one period with the latched torques held. Two clocks: `sync` advances the
plant one period per SYNC (deterministic: for CI); `realtime` keeps it on the wall clock. Its
periods are phase-locked to the SYNCs, as a drive locks its control cycle to SYNC: a SYNC that
comes late first brings the plant to its own time (the missed periods, with the torque held),
and a thread moves the plant on while no SYNC comes at all. A plant on a free-running grid of
its own sampled the state up to a period before the SYNC and applied the torque up to a period
after it, a random extra delay a real drive does not add. The arm rests on its brakes until a
drive is first enabled: a realtime plant would otherwise drift under the disturbance while
the host starts the drives.
"""
from __future__ import annotations

import logging
import math
import threading
import time

import can
import canopen
import numpy as np

from scara_hil.drive import cob_id
from scara_hil.drive.cia402 import State
from scara_hil.config import Plant
from scara_hil.model.simulated_plant import HeldTorquePlant

from .drive import JointDrive
from .injector import FaultSpec, Injector

log = logging.getLogger("firmware_sim")
# How long stop() may wait for each thread: it returns when they end (within a tick); the bound
# only guards a hang. With 1 s a starved thread could outlive stop() and use a shut bus.
THREAD_STOP_TIMEOUT_S = 30.0
MAX_CATCH_UP = 40          # periods a realtime plant integrates at once; further behind, it resynchronises


class ArmEmulator:
    def __init__(self, plant: Plant, bus: can.BusABC, *, clock: str | None = None,
                 product_codes: tuple[int | None, int | None] = (None, None),
                 supported_modes: tuple[int, ...] | None = None, boot: tuple[bool, bool] = (True, True),
                 faults: list[FaultSpec] = (), wall_clock=time.perf_counter, lockstep: bool = False):
        """lockstep: no thread reads the bus; answer() does, called by the host's LockstepBus
        after each frame it sends (the drives in the host's process, answering in its thread)."""
        self.plant = plant
        self.now = wall_clock               # what the realtime plant follows (a test's own clock)
        self.clock = clock or plant.bus.emulator.clock
        self.network = canopen.Network(bus)
        self.injector = Injector(list(faults), self.network.send_message)
        self.network.send_message = self.injector.send
        self.bus = bus
        self._answering = threading.RLock()
        self.network.notifier = None if lockstep else can.Notifier(bus, self.network.listeners, 0.1)
        emulated = plant.bus.emulator
        self.drives = [JointDrive(profile.node_id, profile.description, self.network, emulated.rated_torque[j],
                                  emulated.encoder_counts[j], product_code=product, supported_modes=supported_modes,
                                  mounting=(emulated.gear_ratio[j], emulated.polarity[j], emulated.zero_offset[j]),
                                  units=profile.units,
                                  max_torque=emulated.max_torque[j] if emulated.max_torque else None)
                       for j, (profile, product) in enumerate(zip(plant.bus.drives, product_codes))]
        self._boot = boot
        self.physics = HeldTorquePlant(plant)
        if emulated.start_pose is not None:          # at rest where it was left
            self.physics.state[:] = [*emulated.start_pose, 0.0, 0.0]
        self.dt = plant.sample_period
        self.syncs = 0
        self.applied = np.zeros(2)          # N·m held by the motors
        self.braked = True                  # until a drive is first enabled
        self.plant_time = self.now()   # realtime clock: the plant has been integrated up to here
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None
        self.network.subscribe(cob_id.SYNC, self._on_sync)

    def start(self) -> "ArmEmulator":
        """Encoders sampled, clocks and watchdog running, and only then the boot-up messages:
        until its boot-up a drive answers nothing, after it everything."""
        q, qd = self.physics.state[:2], self.physics.state[2:]
        for i, drive in enumerate(self.drives):
            drive.sample(drive.scaling.position_to_wire(q[i]), drive.scaling.velocity_to_wire(qd[i]))
        if self.clock == "realtime":
            self._thread = threading.Thread(target=self._run_realtime, name="plant", daemon=True)
            self._thread.start()
        self._watchdog = threading.Thread(target=self._run_watchdog, name="watchdog", daemon=True)
        self._watchdog.start()
        for drive, powered in zip(self.drives, self._boot):
            if powered:                     # one without power never boots
                drive.boot()
        return self

    def _run_watchdog(self, tick: float = 0.005) -> None:
        timeout = self.plant.safety.drive_sync_timeout
        while not self._stop.wait(tick):
            now = time.monotonic()
            with self._lock:
                for drive in self.drives:
                    drive.watchdog(now, drive.sync_timeout(timeout), tick)

    def stop(self) -> None:
        self._stop.set()
        self.injector.cancel()
        for thread in (self._thread, getattr(self, "_watchdog", None)):
            if thread:
                thread.join(THREAD_STOP_TIMEOUT_S)
        for drive in self.drives:
            drive.shutdown()
        if self.network.notifier is not None:
            self.network.notifier.stop(THREAD_STOP_TIMEOUT_S)

    def answer(self) -> None:
        """Read and answer every frame received so far, in the caller's thread (lockstep)."""
        with self._answering:
            while (msg := self.bus.recv(0.0)) is not None:
                for listener in self.network.listeners:
                    listener.on_message_received(msg)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def _apply_timed_faults(self) -> None:
        """Faults that start at a SYNC: silence, bus-off, drive fault, stuck joint."""
        inj = self.injector
        for f in inj.faults:
            if f.at != inj.sync:
                continue
            targets = [d for d in self.drives if f.node in (None, d.node_id)]
            if f.kind == "silence":
                for d in self.drives:
                    d.node.nmt.stop_heartbeat()
            elif f.kind == "bus_off":
                for d in targets:
                    d.bus_off()
            elif f.kind == "drive_fault":
                for d in targets:
                    d.emergency(f.code, fault=True)
            else:
                continue
            inj.injected[f.kind] += 1
        for f in inj.active("stuck_joint"):
            j = f.joint - 1
            if f.at == inj.sync:
                self._stuck_at = self.physics.state[j]
                inj.injected["stuck_joint"] += 1
            self.physics.state[j], self.physics.state[2 + j] = self._stuck_at, 0.0

    def _on_sync(self, can_id, data, timestamp) -> None:
        now = time.monotonic()
        with self._lock:
            if self.clock == "realtime":
                self._catch_up(self.now())
            self.syncs += 1
            self.injector.sync = self.syncs
            self._apply_timed_faults()
            for drive in self.drives:
                if drive.powered:
                    drive.last_sync = now
            q, qd = self.physics.state[:2].copy(), self.physics.state[2:].copy()
            for drive in self.drives:
                drive.latch_torque(self.dt)
        glitch = [0, 0]
        for f in self.injector.active("encoder_glitch"):
            glitch[f.joint - 1] += f.counts
            self.injector.injected["encoder_glitch"] += 1
        # the SYNC's bus timestamp: when it was sent; in lockstep the answer is the SYNC's instant
        since_sync = 0.0 if self.network.notifier is None else max(0.0, time.time() - timestamp)
        frames = [frame for i, drive in enumerate(self.drives)
                  for frame in drive.tpdo_frames(drive.scaling.position_to_wire(q[i]) + glitch[i],
                                                 drive.scaling.velocity_to_wire(qd[i]), since_sync)]
        for cob, data in frames:       # back to back: a master woken by the first finds the rest queued
            self.network.send_message(cob, data)
        with self._lock:               # the period up to the next SYNC, off the SYNC's answer
            # (realtime: unless the plant is there already; a master catching up on a stall sends
            # SYNCs back to back, and the arm does not run ahead of the wall clock for them)
            if self.clock == "sync" or self.plant_time <= self.now():
                self._step()
                self.plant_time += self.dt

    def _catch_up(self, now: float) -> None:
        """The whole periods the plant is behind `now` (a late or missing SYNC), with the torque
        held. Whole: a SYNC reaches the drive after it was due (the master's wake-up, the bus,
        this process's own scheduling), never before, so one up to a period late is still its
        own period's; rounding instead took one half a period late for the next period's, and
        the sample and the torque slipped a period against the master's index."""
        behind = math.floor((now - self.plant_time) / self.dt)
        if behind > MAX_CATCH_UP:
            log.warning("plant %.0f ms behind the wall clock; resynchronised", (now - self.plant_time) * 1e3)
            self.plant_time = now - MAX_CATCH_UP * self.dt
            behind = MAX_CATCH_UP
        for _ in range(max(behind, 0)):
            self._step()
            self.plant_time += self.dt

    def _step(self) -> None:
        """One period of the plant with what the motors produce now (the lock held)."""
        if self.braked:
            if not any(d.state is State.OPERATION_ENABLED for d in self.drives):
                return
            self.braked = False
        for i, drive in enumerate(self.drives):
            self.applied[i] = drive.scaling.torque_from_wire(drive.applied_torque)
        self.physics.step(self.applied)
        for f in self.injector.active("stuck_joint"):
            j = f.joint - 1
            self.physics.state[j], self.physics.state[2 + j] = self._stuck_at, 0.0

    def _run_realtime(self) -> None:
        """Without SYNCs (before the first, after the last, a stalled master) the wall clock
        still moves the arm: the plant is kept within a period of it."""
        while not self._stop.wait(self.dt):
            with self._lock:
                if self.now() - self.plant_time > self.dt:
                    self._catch_up(self.now())
