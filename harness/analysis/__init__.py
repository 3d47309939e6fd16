"""Reading results: the index and result sets, labels, compare, the leaderboard, the reproduction report, the figures
and their styles and gallery."""
