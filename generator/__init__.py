"""Design pipeline and firmware generator: FRF data -> suite A-F -> generated C."""
