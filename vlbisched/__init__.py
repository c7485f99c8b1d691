"""vlbisched."""
