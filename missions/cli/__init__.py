"""The command line: `swathwing inspect | plan | preview | export | upload | standin` (`main`)."""
