"""Force models (one family per module), all following the AbstractForceModel protocol."""
