"""Hidden checks, one module per assignment (instructor only: `rlkit course release` leaves this out)."""
