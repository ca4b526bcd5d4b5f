"""The lead-lag FMU (``tools/bench/fmu/leadlag.c``) built from source with the system C
compiler, as FMI 2.0 or 3.0 co-simulation: the benchmark's and the tests' FMU law, so that no
binary is kept in the repository."""

import os
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

SOURCE = Path(__file__).parent / "fmu" / "leadlag.c"
MODEL = "leadlag"
VARIABLES = (
    # name, value reference, type (FMI 2 / FMI 3), causality, variability, start
    ("y", 1, "Real", "input", "continuous", 0.0),
    ("u", 2, "Real", "output", "continuous", None),
    ("K", 3, "Real", "parameter", "tunable", 2.7),
    ("T_w", 4, "Real", "parameter", "fixed", 10.0),
    ("T_1", 5, "Real", "parameter", "fixed", 0.42),
    ("T_2", 6, "Real", "parameter", "fixed", 0.24),
    ("fail_at", 7, "Integer", "parameter", "fixed", 0),
    ("nan_at", 8, "Integer", "parameter", "fixed", 0),
    ("bad_samples", 9, "Integer", "parameter", "fixed", 5),
)
"""The model's variables (the C source's value references)."""
FMI3_TYPES = {"Real": "Float64", "Integer": "Int32"}


class BuildError(RuntimeError):
    """No C compiler, or the source did not compile."""


def compiler() -> str | None:
    """The system C compiler (``$CC``, else ``cc``), or None."""
    return shutil.which(os.environ.get("CC", "cc"))


def _model_description(version: int) -> str:
    if version == 2:
        rows = []
        for name, vr, kind, causality, variability, start in VARIABLES:
            attrs = "" if start is None else f' start="{start}"'
            rows.append(f'    <ScalarVariable name="{name}" valueReference="{vr}" causality='
                        f'"{causality}" variability="{variability}"><{kind}{attrs}/>'
                        f'</ScalarVariable>')
        index = [v[0] for v in VARIABLES].index("u") + 1
        return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="2.0" '
                f'modelName="{MODEL}" guid="{{{MODEL}-2}}" variableNamingConvention="flat" '
                f'numberOfEventIndicators="0">\n  <CoSimulation modelIdentifier="{MODEL}" '
                f'canHandleVariableCommunicationStepSize="true"/>\n  <ModelVariables>\n'
                + "\n".join(rows) + '\n  </ModelVariables>\n  <ModelStructure>\n    <Outputs>'
                f'<Unknown index="{index}"/></Outputs>\n    <InitialUnknowns><Unknown '
                f'index="{index}"/></InitialUnknowns>\n  </ModelStructure>\n'
                '</fmiModelDescription>\n')
    rows = ['    <Float64 name="time" valueReference="0" causality="independent" '
            'variability="continuous"/>']
    for name, vr, kind, causality, variability, start in VARIABLES:
        attrs = "" if start is None else f' start="{start}"'
        rows.append(f'    <{FMI3_TYPES[kind]} name="{name}" valueReference="{vr}" '
                    f'causality="{causality}" variability="{variability}"{attrs}/>')
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="3.0" '
            f'modelName="{MODEL}" instantiationToken="{{{MODEL}-3}}">\n  <CoSimulation '
            f'modelIdentifier="{MODEL}" canHandleVariableCommunicationStepSize="true"/>\n'
            '  <ModelVariables>\n' + "\n".join(rows) + '\n  </ModelVariables>\n'
            '  <ModelStructure>\n    <Output valueReference="2"/>\n    <InitialUnknown '
            'valueReference="2"/>\n  </ModelStructure>\n'
            '</fmiModelDescription>\n')


def build_fmu(out_dir: Path, version: int = 2) -> Path:
    """Compile the lead-lag for this platform and zip it with its model description into
    ``out_dir/leadlag<version>.fmu`` (FMI ``version``: 2 or 3)."""
    import fmpy

    if version not in (2, 3):
        raise ValueError(f"FMI version 2 or 3, got {version}")
    cc = compiler()
    if cc is None:
        raise BuildError("no C compiler (cc, or $CC) on this machine")
    headers = Path(fmpy.__file__).parent / "c-code"
    platform = fmpy.platform if version == 2 else fmpy.platform_tuple
    with tempfile.TemporaryDirectory() as scratch:
        library = Path(scratch) / f"{MODEL}{fmpy.sharedLibraryExtension}"
        done = subprocess.run([cc, "-O2", "-shared", "-fPIC", f"-DFMI_VERSION={version}",
                               f"-I{headers}", str(SOURCE), "-o", str(library), "-lm"],
                              capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise BuildError(f"{cc} failed on {SOURCE}:\n{done.stderr}")
        out_dir.mkdir(parents=True, exist_ok=True)
        fmu = out_dir / f"{MODEL}{version}.fmu"
        with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("modelDescription.xml", _model_description(version))
            archive.write(library, f"binaries/{platform}/{library.name}")
    return fmu
