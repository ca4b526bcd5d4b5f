"""The recordings' entities: one table of every entity path, its view and its legend.

The viewer's blueprint (``bridge.telemetry.default_blueprint``) shows one view per entry, in
table order, and every writer names its lines from here (``legends``), so one concept reads
the same in every recording. A control law added later registers its own diagnostics
(``register``) before its recording is opened: they then get a view like the rest.
"""

from dataclasses import dataclass

EMULATOR, CONTROLLER, BATCH, SISO_STUDY = "emulator", "controller", "batch", "siso"
"""The recordings: the two processes' files, a batch run's ``run.rrd``, the SISO study's."""


@dataclass(frozen=True)
class Entity:
    path: str
    title: str
    """The view's title."""
    writers: tuple[str, ...]
    """The recordings that write it."""
    labels: tuple[str, ...] = ()
    """Its lines in the legend, in column order (empty: a single unnamed line, or lines the
    writer names at run time, such as the identified parameters)."""
    siso_labels: tuple[str, ...] | None = None
    """The SISO test's lines (the emulator on the SISO plant, the SISO study), where they
    differ."""
    text: bool = False
    """Text rows (events), not scalars."""

    def legend(self, siso: bool = False) -> tuple[str, ...]:
        return self.siso_labels if siso and self.siso_labels is not None else self.labels


ENTITIES: dict[str, Entity] = {}
"""Every entity by its path, in the order of the blueprint's views."""


def register(entity: Entity) -> Entity:
    """Add ``entity`` to the table (or replace the one on its path): recordings opened from now
    on show it in a view of its own and name its lines."""
    ENTITIES[entity.path] = entity
    return entity


def legends(writer: str, siso: bool = False) -> dict[str, list[str]]:
    """Path -> line names of every entity ``writer`` names (``siso``: on the SISO plant)."""
    return {e.path: list(e.legend(siso)) for e in ENTITIES.values()
            if writer in e.writers and e.legend(siso)}


_BOTH = (EMULATOR, BATCH, SISO_STUDY)
_ADDON = (CONTROLLER, BATCH, SISO_STUDY)

for _entity in (
    Entity("plant/output", "Plant output (tie-line power MW, or SISO y)", _BOTH,
           ("P78 (MW)", "UPFC line P (MW)"), siso_labels=("y", "y_ref")),
    Entity("plant/m_se", "m_se and the add-on input u applied", _BOTH, ("m_se", "u applied"),
           siso_labels=("u applied", "u applied")),
    Entity("controller/u", "The add-on's control u, as computed", (CONTROLLER,),
           ("u computed",)),
    Entity("controller/alpha", "Pole-shift factor alpha", _ADDON, ("alpha",),
           siso_labels=("alpha", "feasible low", "feasible high")),
    Entity("controller/theta", "Identified parameters", _ADDON),
    Entity("controller/status", "Add-on status (bridge.wire.CONTROL_STATUS code)",
           (CONTROLLER, BATCH), ("status code",)),
    Entity("controller/mode", "The law's mode: frequency (Hz), damping (%)", (CONTROLLER, BATCH),
           ("mode frequency (Hz)", "mode damping (%)")),
    Entity("controller/validity", "Model validity (prediction error / signal)",
           (CONTROLLER, BATCH), ("model in service", "identifier's estimate")),
    Entity("plant/voltages", "V7 and V_dc (pu)", (EMULATOR, BATCH), ("V7", "V_dc")),
    Entity("plant/speeds", "Generator speeds (pu)", (EMULATOR, BATCH), ("G1", "G2", "G3", "G4")),
    Entity("case/omega", "A case's machine speeds (pu)", (EMULATOR, BATCH)),
    Entity("case/coi", "A case's centre-of-inertia speed deviation (pu) and the add-on input",
           (EMULATOR,), ("COI speed deviation", "u")),
    Entity("case/signal", "A case's declared controller input and its deviation (y)",
           (EMULATOR,)),
    Entity("case/upfc", "A case's UPFC: its line's P (pu), m_se, v_dc (pu)", (EMULATOR,),
           ("P line", "m_se", "v_dc")),
    Entity("timing/emulator", "Emulator timing (us)", (EMULATOR,),
           ("wake jitter", "compute", "loop latency")),
    Entity("timing/controller", "Controller timing (us)", (CONTROLLER,),
           ("wake jitter", "measurement age", "compute")),
    Entity("events/emulator", "Emulator events (watchdog, re-anchors, scenario)", (EMULATOR,),
           text=True),
    Entity("events/controller", "Controller events (add-on states, restarts)",
           (CONTROLLER, BATCH), text=True),
):
    register(_entity)
