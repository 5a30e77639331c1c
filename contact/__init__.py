"""Contact laws for confined particulate systems (thesis Ch. 1.2, 2, 3)."""
