"""Presets shipped with semtrack (``--config NAME``): ``<name>.yaml`` files found with
``importlib.resources``, so they work from an installed wheel too."""
