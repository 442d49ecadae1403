"""bclss test suite, mirroring the generator and bclss_runtime packages."""
