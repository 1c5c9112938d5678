"""Issue 28: coupling honesty at every master step.  Every FMU of the coupling refuses a step
beyond the coupled system's limit with fmi2Error naming it and stays in FMI 2.0's error state;
ModelStructure declares each output's true dependencies; the .ssd carries OMSimulator's
annotation first; the energy account is an acceptance quantity."""

from __future__ import annotations

import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from wetclutch_core.cosim import compare, ssp_package, stability
from wetclutch_core.cosim.instance import FmuInstance

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

fmpy = pytest.importorskip("fmpy")
from fmpy.fmi1 import FMICallException  # noqa: E402


def _member(ssp: Path, name: str, target: Path) -> Path:
    with zipfile.ZipFile(ssp) as zf:
        target.write_bytes(zf.read(f"resources/{name}"))
    return target


@pytest.mark.parametrize("fmu_name", ["wetclutch.fmu", "drivetrain_inertia.fmu"])
def test_every_fmu_of_the_coupling_refuses_a_step_beyond_the_limit_and_stays_refused(
        cosim_dist, tmp_path, fmu_name):
    fmu = _member(cosim_dist["WetClutchDrivetrain.ssp"], fmu_name, tmp_path / fmu_name)
    limit = stability.default_step_limits()["max_step_hub_model"]
    inst = FmuInstance("probe", fmu, tmp_path, {})
    try:
        with pytest.raises(FMICallException) as caught:  # the first step, connectors at 0
            inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.02)
        assert caught.value.status == 3
        assert f"{limit:g} s" in inst.messages[-1][1], inst.messages[-1]
        with pytest.raises(FMICallException) as caught:  # a valid step after it: still error
            inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
        assert caught.value.status == 3
        assert "error state" in inst.messages[-1][1], inst.messages[-1]
    finally:
        inst.close()
    inst = FmuInstance("ok", fmu, tmp_path, {})
    try:  # at the limit: taken (the clutch's compiled step too; the drivetrain without the
        # hub model's inputs takes only its first step that long)
        for k in range(3 if fmu_name == "wetclutch.fmu" else 1):
            inst.fmu.doStep(currentCommunicationPoint=k * limit, communicationStepSize=limit)
    finally:
        inst.close()


def _structure(fmu: Path) -> tuple[dict[int, str], dict[str, str | None]]:
    from lxml import etree

    with zipfile.ZipFile(fmu) as zf:
        root = etree.fromstring(zf.read("modelDescription.xml"))
    names = {i: sv.get("name") for i, sv in
             enumerate(root.find("ModelVariables").findall("ScalarVariable"), start=1)}
    deps = {names[int(u.get("index"))]: u.get("dependencies")
            for u in root.find("ModelStructure/Outputs")}
    return names, deps


def test_model_structure_declares_each_outputs_dependencies(cosim_dist):
    for fmu in ("wetclutch.fmu", "drivetrain_inertia.fmu", "pressure_profile.fmu"):
        names, deps = _structure(cosim_dist[fmu])
        assert deps and all(d is not None for d in deps.values()), fmu  # none left implicit
        problems = fmpy.validation.validate_fmu(str(cosim_dist[fmu]))
        assert problems == [], problems
    names, deps = _structure(cosim_dist["drivetrain_inertia.fmu"])
    index = {n: i for i, n in names.items()}
    assert deps["torque"] == str(index["omega_hub"])  # k theta + c (omega_hub - w)
    assert deps["torque_coupling"] == "" and deps["omega"] == ""  # the state only
    names, deps = _structure(cosim_dist["wetclutch.fmu"])
    index = {n: i for i, n in names.items()}
    assert str(index["omega_in"]) in deps["slip"].split()
    assert deps["W_in"] == "" and deps["hub_time"] == ""
    assert str(index["T_load"]) not in deps["omega_out"].split()


def test_the_package_has_no_algebraic_loop(cosim_dist):
    """Every connection's path through the FMUs' declared dependencies: no cycle."""
    ssp = cosim_dist["WetClutchDrivetrain.ssp"]
    deps = {}
    for component, fmu in ssp_package.COMPONENT_FMUS.items():
        names, outs = _structure(cosim_dist[fmu] if fmu != "wetclutch.fmu"
                                 else _member(ssp, fmu, Path(cosim_dist[fmu]).parent
                                              / "system_clutch.fmu"))
        for out, d in outs.items():
            deps[(component, out)] = {(component, names[int(i)]) for i in d.split()}
    edges = {(e_el, e_c): (s_el, s_c) for s_el, s_c, e_el, e_c in ssp_package.CONNECTIONS}

    def reaches(node, seen):
        for inp in deps.get(node, ()):
            source = edges.get(inp)
            if source is None:
                continue
            if source in seen:
                return True
            if reaches(source, seen | {source}):
                return True
        return False

    for node in deps:
        assert not reaches(node, {node}), node


def test_the_ssd_carries_omsimulators_annotation_first(cosim_dist):
    from lxml import etree

    with zipfile.ZipFile(cosim_dist["WetClutchDrivetrain.ssp"]) as zf:
        root = etree.fromstring(zf.read("SystemStructure.ssd"))
    ns = {"ssd": ssp_package.NS["ssd"], "ssc": ssp_package.NS["ssc"],
          "oms": ssp_package.OMS_NS}
    first = root.find("ssd:System/ssd:Annotations/ssc:Annotation", ns)
    assert first.get("type") == "org.openmodelica"
    master = first.find("oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster", ns)
    assert master.get("description") == "oms-ma"
    assert etree.QName(master).namespace == ssp_package.OMS_NS and master.prefix == "oms"


def test_energy_account_of_a_balanced_and_of_a_drifting_run():
    t = np.linspace(0.0, 4.0, 401)
    w_in = 1e5 * t / 4
    series = {name: np.zeros_like(t) for name, _ in compare.ENERGY_TERMS}
    series["clutch.W_in"] = w_in
    series["clutch.energy_dissipated"] = 0.2 * w_in
    series["drivetrain.W_res"] = 0.8 * w_in
    series["drivetrain.omega"] = np.where(t >= 2.6, 1e-3, 100.0)
    account, ok = compare.energy_acceptance(t, series)
    assert ok == {"energy_account_within_1pct": True, "load_at_rest": True}
    assert abs(account["energy_account"]["account_end_rel"]) < 1e-12
    series["drivetrain.W_damp"] = 0.02 * w_in  # energy from nowhere: 2 % of the input work
    series["drivetrain.omega"] = np.where(t >= 2.6, 0.2 * np.sin(50 * t), 100.0)
    account, ok = compare.energy_acceptance(t, series)
    assert ok == {"energy_account_within_1pct": False, "load_at_rest": False}
    assert account["energy_account"]["account_end_rel"] == pytest.approx(-0.02)
    series.pop("clutch.hub_kinetic_energy")  # a term not recorded: not accepted
    _, ok = compare.energy_acceptance(t, series)
    assert not ok["energy_account_within_1pct"]


def test_omsimulator_runs_the_package_as_shipped(cosim_dist, tmp_path):
    """OMSimulator's command line (skipped where it is not installed: set OMSIMULATOR or put
    it on PATH): exit 0, no error, no algebraic loop, the lock-up of the other masters."""
    import os
    import shutil
    import subprocess

    exe = os.environ.get("OMSIMULATOR") or shutil.which("OMSimulator")
    if not exe:
        pytest.skip("OMSimulator is not installed")
    ssp = shutil.copy(cosim_dist["WetClutchDrivetrain.ssp"], tmp_path)
    done = subprocess.run([exe, "--stopTime=4", "--stepSize=0.001", "--resultFile=r.csv",
                           Path(ssp).name], cwd=tmp_path, capture_output=True, text=True,
                          timeout=600)
    log = done.stdout + done.stderr
    assert done.returncode == 0, log
    assert "0 errors" in log and "alg. loop" not in log.lower(), log
    import csv

    rows = list(csv.reader((tmp_path / "r.csv").open()))
    head = [h.strip('"') for h in rows[0]]
    data = np.array([[float(x) for x in r] for r in rows[1:]])
    t, slip = data[:, 0], np.abs(data[:, head.index(
        "WetClutchDrivetrain.WetClutchDrivetrain.clutch.slip")])
    hits = np.nonzero((t > 0.2) & (slip <= 0.01 * 250.07))[0]
    assert t[-1] == pytest.approx(4.0) and hits.size
    run = __import__("wetclutch_core.cosim.masters", fromlist=["run_libcosim"]).run_libcosim(
        cosim_dist["WetClutchDrivetrain.ssp"], 1e-3, 4.0)
    ref = run.times[np.nonzero((run.times > 0.2)
                               & (np.abs(run["clutch.slip"]) <= 0.01 * 250.07))[0][0]]
    assert abs(t[hits[0]] / ref - 1.0) <= 0.005
