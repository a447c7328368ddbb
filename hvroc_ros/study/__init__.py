"""Study-side pieces that need no node graph: questionnaires, their forms and the report."""
