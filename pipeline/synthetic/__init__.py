"""Ground-truth generators: synthetic mechanical tests and CT phantoms."""
