// Plotly (served from the installed plotly package by /vendor/plotly.min.js, a classic script
// loaded before the modules) and the page's plot configurations.

export const Plotly = window.Plotly;

// No "Share chart" button: plotly.js 4 shows one by default, and it uploads the figure's data
// to Plotly's cloud (nothing of the lab leaves the machine).
export const PLOT_CONFIG = {displaylogo: false, responsive: true, showSendToCloud: false,
                            modeBarButtonsToRemove: ["select2d", "lasso2d", "toImage",
                                                     "sendChartToCloud"]};
// On the maps every click replays a cell: two cells clicked within plotly's double-click
// delay (500 ms) would otherwise count as a double click, whose relayout swallows the next
// click. Zoom is reset with the mode bar's home button.
export const MAP_CONFIG = Object.assign({}, PLOT_CONFIG, {doubleClick: false, doubleClickDelay: 0});
