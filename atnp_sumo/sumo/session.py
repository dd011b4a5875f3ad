"""One SUMO simulation, through libsumo (in process) or TraCI (``--gui``: sumo-gui in a window).

Following sumo-rl: the command is built in one place, the connection object is handed to whoever
needs it (never a global of ours), and :meth:`SumoSession.close` is safe to call twice. libsumo
allows one simulation per process; a second start in the same process closes the first.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from atnp_sumo.lifetime import start_helper, stop_helper
from atnp_sumo.sumo.airview import write_view_settings
from atnp_sumo.sumo.binaries import SumoError, binary, tool_environment

#: [s] how long sumo-gui may take to accept the TraCI connection
GUI_START_S = 15.0


def check_display() -> None:
    """sumo-gui needs a display: refuse at once when there is none to name (an unreachable
    one shows when sumo-gui exits, within a fraction of a second)."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                  or os.environ.get("WAYLAND_DISPLAY")):
        raise SumoError("sumo-gui needs a display, and DISPLAY is not set (leave out --gui, "
                        "replay with --headless, or run under Xvfb: xvfb-run python -m ...)")


def _sumo_exceptions():
    import traci

    return (traci.exceptions.TraCIException, traci.exceptions.FatalTraCIError)


INTERFACES = ("auto", "libsumo", "traci")


def resolve_interface(setting: str, *, gui: bool = False) -> str:
    """``libsumo`` or ``traci`` for a run. ``auto`` (the default) and ``libsumo`` drive SUMO
    in this process through libsumo; ``traci`` (and sumo-gui, always) through TraCI to a SUMO
    process of its own. sumo-rl's ``LIBSUMO_AS_TRACI``, when set, makes the ``traci`` package
    itself load libsumo (its own rule), so TraCI is then refused with one line."""
    wanted = "traci" if gui else ("traci" if setting == "traci" else "libsumo")
    if wanted == "traci" and "LIBSUMO_AS_TRACI" in os.environ:
        what = "--gui" if gui else "TraCI (sumo.interface = 'traci')"
        raise SumoError(f"{what} needs the traci package, but LIBSUMO_AS_TRACI is set, which "
                        "makes it load libsumo: unset it (or use libsumo)")
    return wanted


class SumoSession:
    """Start SUMO on a ``.sumocfg``; ``conn`` is the libsumo module or the TraCI connection.
    ``interface`` (:func:`resolve_interface`): libsumo in this process, or TraCI to a ``sumo``
    (or, with ``gui``, ``sumo-gui``) process of its own; the same calls either way."""

    def __init__(self, sumocfg: Path, *, gui: bool = False, step_length_s: float = 1.0,
                 extra_args: tuple[str, ...] = (), label: str | None = None,
                 interface: str = "auto", end_s: float | None = None,
                 output_prefix: str | None = ""):
        self.sumocfg = Path(sumocfg)
        self.gui = gui
        self.interface = resolve_interface(interface, gui=gui)
        self.step_length_s = step_length_s
        self.extra_args = tuple(extra_args)
        # a run's end is the air model's (None: SUMO is stepped until told to stop); its outputs
        # carry no prefix (None: the configuration's own, as for a replay)
        self.end_s = end_s
        self.output_prefix = output_prefix
        # TraCI's connections are per process and by label: one of its own per session
        self.label = label or f"atnp-{os.getpid()}-{id(self):x}"
        self.conn = None
        self.reached_s = 0.0  # the time the last step_to reached
        # sumo-gui's view settings, in a folder of the session's own
        self._gui_dir: tempfile.TemporaryDirectory | None = None
        self.gui_settings: Path | None = None
        self._proc = None  # sumo or sumo-gui through TraCI: a helper process of the run
        self._console = None  # a ConsoleCapture: libsumo's messages to a sink while it steps

    def command(self) -> list[str]:
        return [
            str(binary("sumo-gui" if self.gui else "sumo")),
            "-c", str(self.sumocfg),
            "--step-length", f"{self.step_length_s:g}",
            "--no-step-log", "true",
            "--duration-log.disable", "true",
            "--end", "1e9" if self.end_s is None else f"{self.end_s:g}",
            # a run folder's configuration prefixes its outputs for replays; the run does not
            *(("--output-prefix", self.output_prefix) if self.output_prefix is not None
              else ()),
            # sumo-gui: start at once and close at the end, so the run can write its summary
            *(("--start", "--quit-on-end") if self.gui else ()),
            *(("--gui-settings-file", str(self.gui_settings)) if self.gui_settings else ()),
            *self.extra_args,
        ]

    def start(self):
        if not self.sumocfg.is_file():
            raise SumoError(f"SUMO configuration not found: {self.sumocfg}")
        # SUMO looks up its own data (schemas, type maps) through SUMO_HOME: a TraCI child is
        # given it in its environment (tool_environment); libsumo, in this process, sets it
        # itself on import when the host has none (its own rule, not ours).
        if self.interface == "traci":
            self.conn = self._start_traci()
        else:
            import libsumo as backend

            try:
                with self.captured():  # SUMO's load warnings too, when capturing already
                    backend.start(self.command())
            except Exception as exc:  # libsumo raises its own TraCIException or RuntimeError
                raise SumoError(f"sumo failed to load {self.sumocfg.name}: "
                                f"{str(exc).strip().splitlines()[-1] if str(exc) else exc}"
                                ) from None
            self.conn = backend
        return self.conn

    def _start_traci(self):
        """sumo or sumo-gui through TraCI, failing within GUI_START_S when it cannot run (no
        display): its process is watched while the connection is tried, instead of
        traci.start's 60 retries of a second."""
        import traci
        from sumolib.miscutils import getFreeSocketPort

        name = "sumo-gui" if self.gui else "sumo"
        if self.gui:
            check_display()
            self._gui_dir = tempfile.TemporaryDirectory(prefix="atnp-gui-")
            self.gui_settings = write_view_settings(Path(self._gui_dir.name))
        port = getFreeSocketPort()
        with tempfile.TemporaryFile(mode="w+") as errors:
            # a session of its own: a Ctrl-C at the terminal is the run's, which closes SUMO
            proc = start_helper([*self.command(), "--remote-port", str(port)],
                                stdout=subprocess.DEVNULL, stderr=errors,
                                env=tool_environment())
            self._proc = proc
            deadline = time.monotonic() + GUI_START_S
            while True:
                if time.monotonic() > deadline:
                    stop_helper(proc)
                    raise SumoError(f"{name} did not start within {GUI_START_S:g} s")
                if proc.poll() is not None:
                    stop_helper(proc)
                    self._proc = None
                    errors.seek(0)
                    lines = [line.strip() for line in errors.read().splitlines() if line.strip()]
                    # SUMO's own error first; the X libraries' chatter (Fontconfig) is no reason
                    said = ([line for line in lines if line.startswith("Error:")]
                            or [line for line in lines if not line.startswith("Fontconfig")])
                    raise SumoError(f"{name} failed to start: "
                                    + (said[-1] if said else f"exit code {proc.returncode}"))
                try:
                    traci.init(port, numRetries=0, label=self.label, proc=proc)
                    break
                except traci.exceptions.FatalTraCIError:  # not listening yet
                    time.sleep(0.05)
                except traci.exceptions.TraCIException as exc:
                    if "already active" in str(exc):
                        stop_helper(proc)
                        raise SumoError(f"{name} failed to start: {exc}") from None
                    time.sleep(0.05)  # the process ended meanwhile: poll() says why
        return traci.getConnection(self.label)

    def time(self) -> float:
        return float(self.conn.simulation.getTime())

    def capture_console(self, sink, path: Path | None = None, *, keep: bool = False) -> None:
        """From now on, what SUMO prints while it runs (:meth:`start`, :meth:`step_to`,
        whatever runs inside :meth:`captured`) goes to ``sink(text)`` (whole lines) instead of
        stderr (:mod:`atnp_sumo.sumo.console`); ``path`` names the capture file (in the run
        folder: SUMO's last words survive a crash there; ``keep``: it stays after the run too,
        when SUMO wrote to it). Only libsumo prints into this process; a TraCI SUMO's console
        is its own, so this does nothing there. May be called before :meth:`start`."""
        from atnp_sumo.sumo.console import ConsoleCapture

        if self.interface == "libsumo" and self._console is None:
            self._console = ConsoleCapture(sink, path, keep=keep)

    @contextlib.contextmanager
    def captured(self):
        """SUMO's console captured for the calls inside (nothing without a capture). When the
        calls raise, a failure to hand the captured text over does not replace their error."""
        console = self._console
        if console is None:
            yield
            return
        console.begin()
        try:
            yield
        except BaseException:
            with contextlib.suppress(Exception):
                console.end()
            raise
        console.end()

    def step_to(self, t: float) -> None:
        try:
            with self.captured():
                self.conn.simulationStep(t)
        except _sumo_exceptions() as exc:
            # the last time reached, not the time now: a closed window has no time to ask
            what = ("sumo-gui was closed" if self.gui and "closed" in str(exc).lower()
                    else f"sumo failed: {exc}")
            raise SumoError(f"{what} (after t = {self.reached_s:g} s)") from None
        self.reached_s = t

    def close(self) -> None:
        """SUMO closed first, then its console handed back: a failure to print what SUMO said
        (stderr a closed pipe, a Ctrl-C) never leaves SUMO open."""
        console = self._console
        try:
            conn, self.conn = self.conn, None
            if conn is not None:
                # Already closed, or the GUI window was shut: nothing is left to do.
                with contextlib.suppress(Exception), self.captured():
                    conn.close()
            proc, self._proc = self._proc, None
            if proc is not None:  # it quits once TraCI closes; what it left behind goes too
                stop_helper(proc, grace_s=10.0)
            gui_dir, self._gui_dir = self._gui_dir, None
            if gui_dir is not None:
                gui_dir.cleanup()
        finally:
            self._console = None
            if console is not None:
                console.release()

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.close()
        return False
