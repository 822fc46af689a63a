"""``pomona demo``: placeholder, replaced below once the synthetic world lands."""
