"""G-code front end: text -> blocks (parser) -> motion segments (interpreter). No Pinocchio here."""
