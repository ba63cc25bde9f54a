"""Layer 6, files: scenario files (:mod:`.scenario_file`, read section by section by
:mod:`.sections`, :mod:`.initial` and :mod:`.target_table`, key by key with
:mod:`.checking`; compass bearings, the wind's "from" and latitude/longitude converted by
:mod:`.frames`), ``--set`` overrides (:mod:`.overrides`), TOML and strict JSON
(:mod:`.tomlio`, :mod:`.jsonio`, :mod:`.canonical`), Parquet and CSV tables (:mod:`.tables`)
and a scenario as a table (:mod:`.scenario_table`). The formats: :doc:`/formats/index`."""

__all__: list[str] = []
