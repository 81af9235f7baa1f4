"""The truth-orbit FMU: C sources, model descriptions and the build (see ``docs/truth_model.md``).

Use :func:`fmu.build.build_fmu` to get a built ``.fmu`` archive.
"""
