"""Reproduced results of the thesis, one module per figure or table.

Each study module exposes ``run(out_dir, quick=False, progress=True) -> dict`` that writes its
figures and files into ``out_dir`` and returns the machine-readable summary, and a ``TITLE``;
optionally ``report(summary) -> str``, the readable result ``omnispin study`` prints.
``omnispin study NAME`` runs the module registered under ``NAME`` in :data:`STUDIES`.
"""

__all__ = ["STUDIES"]

STUDIES: dict[str, str] = {
    "monospinner-fit": "omnispin.studies.monospinner_fit",
    "monospinner-cases": "omnispin.studies.monospinner_cases",
    "monospinner-flight": "omnispin.studies.monospinner_flight",
    "monospinner-design": "omnispin.studies.monospinner_design",
    "omav-mismatch": "omnispin.studies.omav_mismatch",
    "omav-compensation": "omnispin.studies.omav_compensation",
    "omav-sliding": "omnispin.studies.omav_sliding",
    "omav-sliding-ppo": "omnispin.studies.omav_sliding_ppo",
    "omav-informative": "omnispin.studies.omav_informative",
    "mpc": "omnispin.studies.mpc",
}
