"""The config: typed schemas and numeric ranges (`settings`), their storage in Hydra's ConfigStore (`schemas`) and
their cached description for torch-free start-up (`schema_cache`), the one check of a composed config
(`validation`), and a run folder's config and checkpoint as later commands read them (`run_folder`)."""
