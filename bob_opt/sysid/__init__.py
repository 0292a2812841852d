"""System identification: excitation, a run on the arm, the fit and the identified model file."""
