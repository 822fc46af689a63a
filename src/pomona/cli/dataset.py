"""``pomona dataset show|convert``: placeholder until the dataset module lands."""
