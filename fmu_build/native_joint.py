"""The native joint FMUs (issue 25): one joint design each, the way Modelica tools export an FMU.

``fmus/mbej-native.fmu`` (FMI 2.0) and ``fmus/mbej-native-fmi3.fmu`` (FMI 3.0), model identifier
``MbejJointNative``, are built by `fmu_build.native_models.build_native_fmus` (``model=JOINT``) for the
default design: the C model of ``mbej_fmu/c/`` behind the generic FMI layer, and in ``resources/`` the
design's modal basis (`mbej_fmu.basis_file`, from the basis cache).  The binaries do not depend on the
design: :func:`export_joint_fmu` makes the FMU of any other design from them without compiling, with
the design's basis and a model description whose fixed parameters start at the design's values (the
FMU refuses any other value with a message naming the parameter and this command); the parameters
that do not enter the basis (`mbej_fmu.basis_file.TUNABLE`) stay tunable.

Variables, value references, units, causalities, start values and dependencies are the PythonFMU
joint's (``mbej_fmu/interface.py``): a master swaps one for the other without changing a connection.
"""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import tempfile
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _physics_digest_parts():
    """(name, bytes) of what a basis file's contents follow from: the modules that compute a basis and
    write the file (basis_cache.CODE, basis_file.py, the interface table)."""
    import mbej_fmu
    from mbej_fmu import basis_cache
    pkg = Path(mbej_fmu.__file__).resolve().parent
    names = (*basis_cache.CODE, "basis_file.py", "interface.py", "stepper.py")
    return [(f"mbej_fmu/{n}", (pkg / n).read_bytes()) for n in names]


def resource_inputs():
    """What the default FMU's resources are made of, for the build's staleness digest."""
    from mbej_fmu.params import MBEJParams
    return _physics_digest_parts() + [("design", repr(MBEJParams()).encode())]


def _starts(p, x_monitor=None, dt=None):
    """{value reference: (name, start)} of the tunable parameters and inputs of an FMU of design ``p``."""
    from mbej_fmu.basis_file import TUNABLE
    from mbej_fmu.interface import INTERFACE
    out = {}
    given = {"x_monitor": x_monitor, "dt": dt}
    for vr, r in enumerate(INTERFACE.rows):
        if r.causality == "input":
            out[vr] = (r.name, float(r.start))
        elif r.causality == "parameter" and r.name in TUNABLE:
            value = given.get(r.name)
            if value is None:
                value = getattr(p, r.name) if hasattr(p, r.name) else r.start
            out[vr] = (r.name, float(value))
    return out


def default_resources(folder, token):
    """The default design's basis file in ``folder`` for the FMU of ``token``: {name: path}."""
    from mbej_fmu import basis_file
    from mbej_fmu.params import MBEJParams
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    p = MBEJParams()
    path = basis_file.write(folder / basis_file.FILE_NAME, p, token, _starts(p))
    return {basis_file.FILE_NAME: path}


def design_interface(p, starts):
    """The interface table with the start values of an FMU of design ``p``: the fixed parameters at
    the design's values, the tunable parameters and inputs at ``starts`` {vr: (name, value)}."""
    from cosim_common.fmi_table import Interface
    from mbej_fmu.design import FIXED
    from mbej_fmu.interface import INTERFACE
    rows = []
    for vr, r in enumerate(INTERFACE.rows):
        if r.causality == "parameter" and r.name in FIXED:
            v = getattr(p, r.name)
            r = dataclasses.replace(r, start=int(v) if r.type == "Integer" else float(v))
        elif vr in starts:
            r = dataclasses.replace(r, start=int(starts[vr][1]) if r.type == "Integer" else starts[vr][1])
        rows.append(r)
    return Interface(rows, INTERFACE.model_name, INTERFACE.description, INTERFACE.default_experiment,
                     INTERFACE.legend, INTERFACE.notes)


def _design_token(base_token, p, starts):
    from mbej_fmu.design import design_digest
    text = json.dumps([base_token, design_digest(p), sorted(starts.items())], sort_keys=True)
    d = hashlib.sha256(text.encode()).hexdigest()
    return "{" + f"{d[:8]}-{d[8:12]}-{d[12:16]}-{d[16:20]}-{d[20:32]}" + "}"


def source_info(source):
    """(instantiation token, FMI version, {fixed parameter: start value}) of a native joint FMU file,
    from its model description (kept per file identity: a study asks once per crossing)."""
    st = os.stat(source)
    return _source_info(str(Path(source).resolve()), st.st_size, st.st_mtime_ns)


@functools.lru_cache(maxsize=16)
def _source_info(path, size, mtime):
    import xml.etree.ElementTree as ET

    from mbej_fmu.design import FIXED
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    v2 = root.get("fmiVersion", "").startswith("2")
    token = root.get("guid" if v2 else "instantiationToken")
    fixed = {}
    for el in root.find("ModelVariables"):
        name = el.get("name")
        if name in FIXED:
            start = (el.find("*").get("start") if v2 else el.get("start"))
            fixed[name] = float(start)
    return token, 2 if v2 else 3, fixed


def is_native_joint(path):
    """Whether ``path`` is a native joint FMU of ours (its model identifier)."""
    try:
        with zipfile.ZipFile(path) as z:
            return b'modelIdentifier="MbejJointNative"' in z.read("modelDescription.xml")
    except (OSError, KeyError, zipfile.BadZipFile):
        return False


def export_joint_fmu(p, dest, source, x_monitor=None, dt=None):
    """Write the native joint FMU of design ``p`` (`mbej_fmu.params.MBEJParams`) to ``dest``, with the
    binaries and the FMI version of the native joint FMU ``source`` (any design), the design's basis,
    start values of ``x_monitor`` and ``dt`` if given.  No compiler needed.  Atomic (a temporary file
    renamed).  Returns ``dest`` as a Path.  Raises ValueError for a design the native joint cannot step
    (a reduced state matrix not diagonalisable well enough, more modes than it holds)."""
    import xml.etree.ElementTree as ET

    from fmpy.validation import validate_fmu

    from mbej_fmu import basis_file

    from .model_description import native_model_description
    from .native_models import JOINT, generation_tool
    dest = Path(dest)
    base_token, fmi_version, _ = source_info(source)
    starts = _starts(p, x_monitor, dt)
    with zipfile.ZipFile(source) as z:
        binaries = {n: z.read(n) for n in z.namelist() if n.startswith("binaries/") and not n.endswith("/")}
    token = _design_token(base_token, p, starts)
    iface = design_interface(p, starts)
    xml = native_model_description(iface, fmi_version, JOINT.model_name, JOINT.model_identifier, token,
                                   generation_tool())
    ET.fromstring(xml)  # (well formed)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
    try:
        with tempfile.TemporaryDirectory(prefix="mbej_joint_export_") as work:
            res = basis_file.write(Path(work) / basis_file.FILE_NAME, p, token, starts)
            with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
                z.writestr("modelDescription.xml", xml)
                for name, data in sorted(binaries.items()):
                    z.writestr(name, data)
                z.write(res, f"resources/{basis_file.FILE_NAME}")
        problems = validate_fmu(str(tmp))
        if problems:
            raise RuntimeError(f"{dest.name} does not validate:\n" + "\n".join(problems))
        os.replace(tmp, dest)
    finally:
        tmp.unlink(missing_ok=True)
    return dest


def design_fmu(p, source):
    """The native joint FMU of design ``p`` made from the native joint FMU ``source``: ``source`` itself
    where it was made for ``p``, else ``designs/mbej-native-<digest>.fmu`` beside it, exported once and
    reused (a study's points of one design share it; workers writing it at once each rename a whole
    file).  The digest covers the source's token (its binaries and build) and the design."""
    from mbej_fmu.design import FIXED, design_digest
    token, version, fixed = source_info(source)
    if all(fixed.get(name) == float(getattr(p, name)) for name in FIXED):
        return Path(source)
    key = hashlib.sha256(f"{token};{design_digest(p)}".encode()).hexdigest()[:20]
    dest = Path(source).resolve().parent / "designs" / f"mbej-native-{key}{'' if version == 2 else '-fmi3'}.fmu"
    if not dest.is_file():
        export_joint_fmu(p, dest, source)
    return dest
