// Plotly (served from the installed plotly package by /vendor/plotly.min.js, a classic script
// loaded before the modules) and the page's plot configurations.

export const Plotly = window.Plotly;

export const PLOT_CONFIG = {displaylogo: false, responsive: true,
                            modeBarButtonsToRemove: ["select2d", "lasso2d", "toImage"]};
// On the maps every click replays a cell: two cells clicked within plotly's double-click
// delay (500 ms) would otherwise count as a double click, whose relayout swallows the next
// click. Zoom is reset with the mode bar's home button.
export const MAP_CONFIG = Object.assign({}, PLOT_CONFIG, {doubleClick: false, doubleClickDelay: 0});
