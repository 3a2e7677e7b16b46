//! FLS chain-link detector and multibeam blob detector
