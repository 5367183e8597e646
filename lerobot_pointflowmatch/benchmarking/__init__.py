"""``pfm-benchmark``'s machinery: the runs (:mod:`.runner`), the methods and budgets compared
(:mod:`.budgets`), and the report (:mod:`.report`)."""
