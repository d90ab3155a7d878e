"""What a reader sees: comparisons, outcome tables, the report and its plots, the crawl animation, GrouPS's
synergies, a co-design study's page. Imports jobs and the rooms below."""
