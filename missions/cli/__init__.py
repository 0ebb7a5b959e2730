"""The command line: parsing and printing only (settings are resolved by `missions.settings`).

`main` builds the parser and runs a sub-command; `plan` holds inspect, plan, preview and export;
`fly` holds upload, standin, simulate and flown; `common` what they share.
"""
