"""``pomona eval …``: placeholder."""
