"""One Drake LeafSystem per file, each a thin wrapper over mcc_drake.control."""
