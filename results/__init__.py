"""What a run leaves behind, computed from its recorded trajectory alone:
metrics (`metrics`), plots (`plots`) and the report (`report`). Used by the
in-process runner and by the ground station alike."""
