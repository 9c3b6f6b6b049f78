"""Pure math of the controller (numpy, pinocchio). No Drake System in this subpackage."""
